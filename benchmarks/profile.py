"""Where a rollout step's time goes: the rollout timed with its pieces taken out one after another.

Timing each piece on its own measures mostly call overhead, and XLA drops work
whose result nobody reads; so this times the whole batched rollout (the
shipped ``pitchjax.sim.rollout``) with pieces swapped for nothing, cumulatively,
and charges each piece the time its removal saves:

1. ``mjx.forward`` replaced by the stages this model needs (kinematics,
   com_pos, crb, factor_m, com_vel, rne, the solve): what the others cost;
2. the ball's velocity ``J(q) qdot`` (every RK4 stage) replaced by zeros;
3. the MTG and passive torques replaced by a constant;
4. the bias forces (com_vel, rne) left out;
5. the mass matrix (crb, its factorization, the solve) left out;
6. the kinematics left out: what is left is the scan and the RK4 arithmetic.

Each variant's results are wrong by design; only its time is read.  Also: the
same rollout with MJX's dense mass matrix (``jacobian="dense"``) against the
sparse one the MJCF asks for.

    python benchmarks/profile.py [--batch 512] [--out benchmarks/results/profile.md]
"""

import argparse
import contextlib
import functools
import tempfile
import time
from unittest import mock

import jax
import jax.numpy as jnp
from mujoco import mjx

import pitchjax
from pitchjax import devices, model, mtg, objective, results, sim, timings


def _needed(m, d, *, rne=True, inertia=True, kinematics=True):
  """mjx.forward's stages that this model needs (optionally fewer); qacc = M^-1 (tau - bias)."""
  if not kinematics:
    return d.replace(qacc=d.qfrc_applied * 1.0001)
  d = mjx.com_pos(m, mjx.kinematics(m, d))
  # Kept alive through qacc when the stages that read them are left out.
  keep = 1e-30 * (jnp.sum(d.cdof) + jnp.sum(d.subtree_com))
  if rne:
    d = mjx.rne(m, mjx.com_vel(m, d))
  if not inertia:
    return d.replace(qacc=d.qfrc_applied - d.qfrc_bias + keep)
  d = mjx.fwd_acceleration(m, mjx.factor_m(m, mjx.crb(m, d)))
  return d.replace(qacc=d.qacc_smooth + keep)


def _no_ball(model, d):
  return jnp.zeros(3, d.qpos.dtype), jnp.zeros(3, d.qpos.dtype)


def _constant_torques(params, t0, dt, q, qdot, t_on, t_off, width=0.0):
  return jnp.full(q.shape, 1.0, q.dtype) + t0 * t_on[0], jnp.zeros(t_on.shape, q.dtype)


# (label, the piece the step charged to it, patches applied cumulatively)
_STEPS = [
  ("mjx.forward's stages this model does not use (actuation, tendons, constraints, sensors)", {"forward": _needed}),
  ("ball velocity J(q) qdot, at every RK4 stage", {"ball": _no_ball}),
  ("MTG and passive torques", {"torques": _constant_torques}),
  ("bias forces (com_vel, rne)", {"forward": functools.partial(_needed, rne=False)}),
  ("mass matrix (crb, factor_m, solve)", {"forward": functools.partial(_needed, rne=False, inertia=False)}),
  ("kinematics and com_pos", {"forward": functools.partial(_needed, kinematics=False)}),
]


@contextlib.contextmanager
def _patched(forward=None, ball=None, torques=None):
  with contextlib.ExitStack() as stack:
    if forward is not None:
      stack.enter_context(mock.patch.object(sim.mjx, "forward", forward))
    if ball is not None:
      stack.enter_context(mock.patch.object(sim, "_ball", ball))
    if torques is not None:
      stack.enter_context(mock.patch.object(mtg, "joint_torques", torques))
    yield


def _time(arm, x, n_steps, dt, patches):
  with _patched(**patches):
    fn = jax.jit(jax.vmap(functools.partial(sim.rollout, arm, n_steps=n_steps, dt=dt)))
    t0 = time.perf_counter()
    jax.block_until_ready(fn(x))
    compile_s = time.perf_counter() - t0
    return results.best_of(lambda: jax.block_until_ready(fn(x)), 5), compile_s


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--batch", type=int, default=512)
  parser.add_argument("--out", default="benchmarks/results/profile.md")
  args = parser.parse_args()
  arm = pitchjax.load_model()
  problem = objective.Problem(arm)
  n, dt, b = problem.n_steps, problem.dt, args.batch
  x = devices.shard(jnp.asarray(timings.random_valid(0, b), arm.params.t_max.dtype))[0]

  full, full_compile = _time(arm, x, n, dt, {})
  with tempfile.NamedTemporaryFile("w", suffix=".xml") as f:
    f.write(model.default_path().read_text().replace('jacobian="sparse"', 'jacobian="dense"'))
    f.flush()
    dense, _ = _time(pitchjax.load_model(f.name), x, n, dt, {})
  rows, patches, before = [], {}, full
  for label, patch in _STEPS:
    patches = {**patches, **patch}
    t, _ = _time(arm, x, n, dt, patches)
    rows.append((label, before - t))
    before = t
  rows.append(("what is left: the scan, the RK4 arithmetic", before))

  env = results.environment()
  us = 1e6 / (b * n)  # s per batch -> us per step per rollout
  results.write_table(
    args.out,
    [
      "# Where a rollout step's time goes (benchmarks/profile.py)",
      "",
      f"Device: {env['device']['kind']} ({env['device']['platform']}) x {env['device']['count']}; "
      f"jax {env['versions']['jax']}, mujoco-mjx {env['versions']['mujoco-mjx']}. Batch {b}, "
      f"{arm.params.t_max.dtype}, RK4 {n} steps (4 dynamics evaluations a step), best of 5. "
      "Each row: what taking that piece out of the rollout (on top of the rows above it) saved.",
      "",
      f"Whole rollout: {full * 1e3:.1f} ms a batch ({full_compile:.1f} s to compile), {full * us:.2f} us per step "
      f"per rollout; with MJX's dense mass matrix instead of the sparse one: {dense * us:.2f} us "
      f"({dense / full:.2f}x).",
      "",
      "| piece | us per step per rollout | share |",
      "| --- | --- | --- |",
      *(f"| {label} | {t * us:.2f} | {t / full:.0%} |" for label, t in rows),
    ],
  )


if __name__ == "__main__":
  main()
