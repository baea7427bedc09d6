"""Convergence study: integrator and step against a converged fine-step reference.

For the paper's Table IV timings and a few random valid timing vectors, each
(integrator, step) is compared with RK4 at 0.06 s / 19200 in float64 (itself
checked against 0.06 s / 9600).  Errors are measured in float64 (discretisation
only) and, for the chosen default, also in float32 (what users run).  The time
per rollout is one unbatched, jitted float32 rollout on this machine, compile
time excluded.

    python benchmarks/convergence.py [--out benchmarks/results/convergence.md]
"""

import argparse
import importlib.metadata
import platform
import time

import jax
import numpy as np

import pitchjax
from pitchjax import paper, results, sim

_REFERENCE_STEPS = 19200
_CANDIDATES = {"euler": (300, 600, 1200, 2400, 4800), "rk4": (30, 60, 80, 96, 100, 120, 160, 240, 480)}
_N_RANDOM = 4


def _timing_set(seed=0):
  random = pitchjax.timings.random_valid(seed, _N_RANDOM)
  return np.concatenate([pitchjax.timings.as_array(pitchjax.paper_timings())[None], random])


def _errors(traj, ref, n):
  """Max over the timing set of the relative ball-speed error at release and the joint-angle error (deg)."""
  stride = _REFERENCE_STEPS // n
  speed = np.linalg.norm(np.asarray(traj.ball_vel)[:, -1], axis=-1)
  ref_speed = np.linalg.norm(np.asarray(ref.ball_vel)[:, -1], axis=-1)
  dq = np.rad2deg(np.abs(np.asarray(traj.q) - np.asarray(ref.q)[:, ::stride]))
  return np.max(np.abs(speed / ref_speed - 1)), np.max(dq[:, -1]), np.max(dq)


def _time_per_rollout(model, integrator, n, x, repeats=20):
  dt = paper.DURATION / n
  jax.block_until_ready(pitchjax.simulate(model, x, integrator=integrator, dt=dt))
  t0 = time.perf_counter()
  for _ in range(repeats):
    jax.block_until_ready(pitchjax.simulate(model, x, integrator=integrator, dt=dt))
  return (time.perf_counter() - t0) / repeats


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--out", default="benchmarks/results/convergence.md")
  args = parser.parse_args()
  x = _timing_set()
  with jax.enable_x64(True):
    model64 = pitchjax.load_model()
    ref = pitchjax.simulate(model64, x, integrator="rk4", dt=paper.DURATION / _REFERENCE_STEPS)
    half = pitchjax.simulate(model64, x, integrator="rk4", dt=paper.DURATION / (_REFERENCE_STEPS // 2))
    ref_check = _errors(half, ref, _REFERENCE_STEPS // 2)
    rows = []
    for integrator, ns in _CANDIDATES.items():
      for n in ns:
        traj = pitchjax.simulate(model64, x, integrator=integrator, dt=paper.DURATION / n)
        rows.append((integrator, n, *_errors(traj, ref, n)))
        print(rows[-1], flush=True)
  model32 = pitchjax.load_model()
  lines = [
    "# Convergence of the rollout (benchmarks/convergence.py)",
    "",
    f"Device: {jax.devices()[0].device_kind} ({platform.processor() or platform.machine()}), "
    f"jax {jax.__version__}, mujoco-mjx {importlib.metadata.version('mujoco-mjx')}.",
    f"Timing set: Table IV and {_N_RANDOM} random valid vectors (seed 0); errors are the max over the set.",
    f"Reference: RK4, {_REFERENCE_STEPS} steps, float64; against {_REFERENCE_STEPS // 2} steps it differs by "
    f"{ref_check[0]:.1e} in ball speed and {ref_check[2]:.1e} deg in any joint angle.",
    "Time per rollout: one unbatched jitted float32 rollout (`pitchjax.simulate`), compile excluded.",
    "",
    "| integrator | steps | dt (s) | ball speed error | joint angle error at release (deg) "
    "| max joint angle error (deg) | meets 0.1 % / 0.1 deg | time per rollout (ms) |",
    "| --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  for integrator, n, e_speed, e_final, e_max in rows:
    ok = e_speed <= 1e-3 and e_max <= 0.1
    ms = 1e3 * _time_per_rollout(model32, integrator, n, x[0])
    lines.append(
      f"| {integrator} | {n} | {paper.DURATION / n:.3g} | {e_speed:.2e} | {e_final:.3f} | {e_max:.3f} "
      f"| {'yes' if ok else 'no'} | {ms:.1f} |"
    )
  default = pitchjax.simulate(model32, x)
  e32 = _errors(default, ref, int(round(paper.DURATION / sim.DEFAULT_DT)))
  lines += [
    "",
    f"Default ({sim.DEFAULT_INTEGRATOR}, dt = {sim.DEFAULT_DT:.3g} s) run in float32: ball speed error "
    f"{e32[0]:.2e}, joint angle error at release {e32[1]:.3f} deg, max {e32[2]:.3f} deg.",
  ]
  results.write_table(args.out, lines)


if __name__ == "__main__":
  main()
