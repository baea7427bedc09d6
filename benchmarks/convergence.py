"""Convergence study: integrator and step against a converged fine-step reference.

For the paper's Table IV timings, the best known optimum before the steps
started at every switch (where the torque limits bind) and a few random valid
timing vectors, each (integrator, step count) is compared with RK4 at 0.06 s /
19200 in float64 (itself checked against 0.06 s / 9600).  Every rollout's
steps are the regular ones split at the 14 switches (``pitchjax.sim.time_grid``),
so the reference's boundaries include every coarse one and the joint angles
are compared there.  Errors are measured in float64 (discretisation only) and,
for the chosen default, also in float32 (what users run): the ball speed at
release, the joint angles, each joint's extremes (what the range-of-motion
constraints read) and each joint's peak net MTG torque (what the torque limits
read).  The observed order is log2 of the error's ratio from n to 2n steps.
The time per rollout is one unbatched, jitted float32 rollout on this machine,
compile time excluded.

The same study for the upper body (``--model upper-body``: its 0.145 s at the same steps, the timing set its
optimum files given with ``--timings`` and the random vectors).

    python benchmarks/convergence.py [--model paper | upper-body] [--timings A.json ...]
        [--rk4 15,30,...] [--euler 300,600,...] [--out benchmarks/results/convergence.md]
"""

import argparse
import pathlib

import jax
import numpy as np

import pitchjax
from pitchjax import paper, results, sim

_REFERENCE_STEPS = 19200
_CANDIDATES = {"euler": (300, 600, 1200, 2400, 4800), "rk4": (15, 30, 40, 60, 80, 96, 120, 160, 240, 480)}
_N_RANDOM = 4
_OLD_BEST = pathlib.Path(__file__).parent / "results" / "best_known_regular_grid.json"
# The criteria: ball speed 0.1 %, joint angles 0.1 deg (issue 1), peak torque 1 N m (issue 18).
_SPEED_TOL, _ANGLE_TOL_DEG, _PEAK_TOL_NM = 1e-3, 0.1, 1.0


def _timing_set(model, files, seed=0):
  """The study's timing vectors: the model's own (for the paper's, Table IV and the old best known), ``files``'s.

  Args:
    model: the model the timings are of.
    files: timing files (``pitchjax.timings.load``), after the model's own.
    seed: the seed of the random valid vectors that end the set.

  Returns:
    The timing vectors, (n, 2 nm) in s, and the names of all but the random ones.
  """
  names, fixed = [], []
  if model.definition.name == "paper":
    names = ["Table IV", "the best known optimum before issue 18"]
    fixed = [pitchjax.timings.paper_timings(), pitchjax.timings.load(_OLD_BEST)]
  names, fixed = [*names, *files], [*fixed, *map(pitchjax.timings.load, files)]
  random = pitchjax.timings.random_valid(seed, _N_RANDOM, len(model.mtgs), model.definition.duration)
  return np.concatenate([*(np.asarray(pitchjax.timings.as_array(t))[None] for t in fixed), random]), names


def _errors(traj, ref):
  """Max over the timing set: ball speed (relative), joint angle at release and anywhere (deg),
  each joint's extremes (deg) and peak net MTG torque (N m)."""
  t, t_ref = np.asarray(traj.time), np.asarray(ref.time)
  # Every boundary of the coarse grid is one of the reference's: the regular points divide, the switches are
  # shared (to float32's rounding of a time, 4e-9 s, for the default run in float32).
  at = np.stack([_nearest(r, c) for r, c in zip(t_ref, t, strict=True)])
  assert np.all(np.abs(np.take_along_axis(t_ref, at, axis=1) - t) < 1e-8)
  q, q_ref = np.rad2deg(np.asarray(traj.q)), np.rad2deg(np.asarray(ref.q))
  dq = np.abs(q - np.take_along_axis(q_ref, at[..., None], axis=1))
  speed = np.linalg.norm(np.asarray(traj.ball_vel)[:, -1], axis=-1)
  ref_speed = np.linalg.norm(np.asarray(ref.ball_vel)[:, -1], axis=-1)
  extremes = max(np.abs(f(q, axis=1) - f(q_ref, axis=1)).max() for f in (np.max, np.min))
  peak = np.abs(np.asarray(traj.mtg_peak).max(axis=1) - np.asarray(ref.mtg_peak).max(axis=1)).max()
  return np.max(np.abs(speed / ref_speed - 1)), np.max(dq[:, -1]), np.max(dq), extremes, peak


def _nearest(grid, t):
  """The index of the point of the sorted ``grid`` nearest to each of ``t`` (a dense difference matrix of two
  fine grids would not fit in memory: 40 GB for the upper body's)."""
  i = np.clip(np.searchsorted(grid, t), 1, len(grid) - 1)
  return i - (t - grid[i - 1] <= grid[i] - t)


def _order(rows, integrator, column):
  """log2 of the error ratio for each doubling of the step count among the rows of ``integrator`` (to a step: the
  paper's counts scaled to another duration round)."""
  errors = {n: row[column] for i, n, *row in rows if i == integrator}
  doubled = {n: m for n in errors for m in errors if abs(m - 2 * n) <= 1}
  return {n: np.log2(errors[n] / errors[m]) for n, m in doubled.items()}


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--model", choices=tuple(pitchjax.MODELS), default="paper")
  parser.add_argument(
    "--timings", nargs="*", default=[], help="optima (timing files) for the timing set, after the model's own"
  )
  parser.add_argument("--out", default="benchmarks/results/convergence.md")
  for integrator, counts in _CANDIDATES.items():
    parser.add_argument(
      f"--{integrator}",
      type=lambda v: tuple(int(n) for n in v.split(",") if n),
      default=counts,
      help=f"{integrator}'s step counts over the paper's 60 ms, the same steps for another duration "
      f"(default {','.join(map(str, counts))}; '' for none)",
    )
  args = parser.parse_args()
  model32 = pitchjax.load_model(args.model)
  x, names = _timing_set(model32, args.timings)
  # The paper's steps over its 60 ms, the same step for another duration.
  duration = model32.definition.duration
  scale = duration / paper.DURATION
  reference_steps = int(round(_REFERENCE_STEPS * scale))
  candidates = {i: tuple(int(round(n * scale)) for n in ns) for i in _CANDIDATES if (ns := getattr(args, i))}
  with jax.enable_x64(True):
    model64 = pitchjax.load_model(args.model)
    kw = {"validate": False}
    ref = pitchjax.simulate(model64, x, integrator="rk4", dt=duration / reference_steps, **kw)
    half = pitchjax.simulate(model64, x, integrator="rk4", dt=duration / (reference_steps // 2), **kw)
    ref_check = _errors(half, ref)
    rows = []
    for integrator, ns in candidates.items():
      for n in ns:
        traj = pitchjax.simulate(model64, x, integrator=integrator, dt=duration / n, **kw)
        rows.append((integrator, n, *_errors(traj, ref)))
        print(rows[-1], flush=True)
  lines = [
    "# Convergence of the rollout (benchmarks/convergence.py)",
    "",
    results.header(),
    f"Model: {args.model}, {duration} s. Timing set: "
    + ", ".join(names)
    + f" and {_N_RANDOM} random valid vectors (seed 0); errors are the max over the set. Steps: the regular ones "
    f"split at the {model32.n_timings} switches ({model32.n_timings} more).",
    f"Reference: RK4, {reference_steps} steps, float64; against {reference_steps // 2} steps it differs by "
    f"{ref_check[0]:.1e} in ball speed, {ref_check[2]:.1e} deg in any joint angle and {ref_check[4]:.1e} N m "
    "in any peak torque.",
    "Time per rollout: one unbatched jitted float32 rollout (`pitchjax.simulate`), compile excluded, best of 20.",
    "",
    "| integrator | steps | dt (s) | ball speed error | joint angle error at release (deg) "
    "| max joint angle error (deg) | joint extremes error (deg) | peak torque error (N m) "
    "| meets 0.1 % / 0.1 deg | meets 1 N m | time per rollout (ms) |",
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  for integrator, n, e_speed, e_final, e_max, e_ext, e_peak in rows:
    ok = e_speed <= _SPEED_TOL and e_max <= _ANGLE_TOL_DEG and e_ext <= _ANGLE_TOL_DEG
    dt = duration / n
    seconds = results.best_of(
      lambda i=integrator, dt=dt: jax.block_until_ready(pitchjax.simulate(model32, x[0], integrator=i, dt=dt, **kw)),
      21,
    )
    lines.append(
      f"| {integrator} | {n} | {dt:.3g} | {e_speed:.2e} | {e_final:.3f} | {e_max:.3f} | {e_ext:.3f} | {e_peak:.3f} "
      f"| {'yes' if ok else 'no'} | {'yes' if e_peak <= _PEAK_TOL_NM else 'no'} | {1e3 * seconds:.1f} |"
    )
  lines += ["", "Observed order, log2(error(n) / error(2n)):", ""]
  for integrator in candidates:
    for column, name in ((0, "ball speed"), (2, "max joint angle"), (4, "peak torque")):
      order = _order(rows, integrator, column)
      lines.append(f"- {integrator}, {name}: " + ", ".join(f"{n} -> 2x: {p:.1f}" for n, p in order.items()))
  default = pitchjax.simulate(model32, x, **kw)
  e32 = _errors(default, ref)
  lines += [
    "",
    f"Default ({sim.DEFAULT_INTEGRATOR}, dt = {sim.DEFAULT_DT:.3g} s) run in float32: ball speed error "
    f"{e32[0]:.2e}, joint angle error at release {e32[1]:.3f} deg, max {e32[2]:.3f} deg, extremes "
    f"{e32[3]:.3f} deg, peak torque {e32[4]:.3f} N m.",
  ]
  results.write_table(args.out, lines)


if __name__ == "__main__":
  main()
