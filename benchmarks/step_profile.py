"""Where a rollout step's time goes: the rollout timed with its pieces taken out one after another.

For either dynamics (``--dynamics``, ``pitchjax.load_model``'s choice): MJX's
stages (kinematics, crb, factor_m, com_vel, rne, the solve), or the pieces of
the default ``chain``'s expression (kinematics and bias forces, the mass
matrix and its solve).

Timing each piece on its own measures mostly call overhead, and XLA drops work
whose result nobody reads; so this times the whole batched rollout (the
shipped ``pitchjax.sim.rollout``, as ``objective.Problem.eval`` runs it) with
pieces swapped for nothing, cumulatively, and charges each piece the time its
removal saves (``_STEPS``): the ball's position and velocity (after the scan),
the MTG and passive torques; then for MJX the bias forces, the mass matrix and
the kinematics, for the chain the mass matrix with its solve, then the
kinematics and bias forces.  What is left is the scan and the RK4 arithmetic.

Each variant's results are wrong by design; only its time is read.  Also, for
MJX: the same rollout with MJX's dense mass matrix (``jacobian="dense"``)
against the sparse one the MJCF asks for, and with the whole ``mjx.forward``
against the stages ``sim._forward`` keeps.

    python benchmarks/step_profile.py [--dynamics mjx] [--batch 512] [--out ...]
"""

import argparse
import contextlib
import functools
import tempfile
import time
from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

import pitchjax
from pitchjax import chain, devices, model, mtg, objective, results, sim, timings


def _without_bias(m, d):
  """``sim._forward`` without com_vel and rne: qacc = M^-1 qfrc_applied."""
  d = mjx.factor_m(m, mjx.crb(m, mjx.com_pos(m, mjx.kinematics(m, d))))
  d = mjx.fwd_acceleration(m, d)
  return d.replace(qacc=d.qacc_smooth)


def _without_inertia(m, d):
  """Only the kinematics, kept alive through qacc = qfrc_applied (+ a negligible term that reads them)."""
  d = mjx.com_pos(m, mjx.kinematics(m, d))
  used = jnp.sum(d.cdof) + jnp.sum(d.subtree_com) + jnp.sum(d.cinert) + jnp.sum(d.ximat)
  return d.replace(qacc=d.qfrc_applied + 1e-30 * used)


def _without_dynamics(m, d):
  return d.replace(qacc=d.qfrc_applied * 1.0001)


def _no_ball(model, d):
  return jnp.zeros(3, d.qpos.dtype), jnp.zeros(3, d.qpos.dtype)


def _no_site(tr, q, qdot):
  zero = (0.0 * q[0],) * 3
  return zero, zero


def _constant_torques(params, activation, q, qdot):
  return tuple(jnp.ones_like(x) + activation[0] for x in q), tuple(jnp.zeros_like(a) for a in activation)


def _without_solve(mass, rhs):
  """qacc = qfrc_applied - bias: the mass matrix, which only the solve reads, drops out."""
  return rhs


def _without_chain(tr, q, qdot, tau):
  return tuple(t * 1.0001 for t in tau)


# Per dynamics: (what is taken out, its replacement), applied cumulatively.
_STEPS = {
  "mjx": [
    ("ball position and velocity J(q) qdot, at every state (after the scan)", {"ball": _no_ball}),
    ("MTG and passive torques", {"torques": _constant_torques}),
    ("bias forces (com_vel, rne)", {"forward": _without_bias}),
    ("mass matrix (crb, factor_m, solve)", {"forward": _without_inertia}),
    ("kinematics and com_pos", {"forward": _without_dynamics}),
  ],
  "chain": [
    ("ball position and velocity, at every state (after the scan)", {"site": _no_site}),
    ("MTG and passive torques", {"torques": _constant_torques}),
    ("mass matrix and its Cholesky solve", {"solve": _without_solve}),
    ("kinematics and bias forces", {"chain": _without_chain}),
  ],
}
_TARGETS = {
  "forward": (sim, "_forward"),
  "ball": (sim, "_ball"),
  "torques": (mtg, "joint_torques"),
  "site": (chain, "site_state"),
  "solve": (chain, "_cholesky_solve"),
  "chain": (chain, "forward"),
}


@contextlib.contextmanager
def _patched(**patches):
  with contextlib.ExitStack() as stack:
    for name, replacement in patches.items():
      stack.enter_context(mock.patch.object(*_TARGETS[name], replacement))
    yield


def _compiled(arm, x, n_steps, dt, patches):
  """The batched rollout traced and compiled with ``patches`` applied; and its compile time (s)."""
  with _patched(**patches):
    rollout = functools.partial(sim.rollout, arm, n_steps=n_steps, dt=dt, unroll_stages=arm.dynamics == "chain")
    fn = jax.jit(jax.vmap(rollout))
    t0 = time.perf_counter()
    jax.block_until_ready(fn(x))
    return fn, time.perf_counter() - t0


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--batch", type=int, default=512)
  parser.add_argument("--dynamics", default="mjx", choices=model.DYNAMICS)
  parser.add_argument("--repeats", type=int, default=7)
  parser.add_argument("--out", help="default: benchmarks/results/step_profile.md (mjx), step_profile_chain.md (chain)")
  args = parser.parse_args()
  out = args.out or f"benchmarks/results/step_profile{'' if args.dynamics == 'mjx' else '_chain'}.md"
  arm = pitchjax.load_model(dynamics=args.dynamics)
  problem = objective.Problem(arm)
  n, dt = problem.n_steps, problem.dt
  x = devices.shard(jnp.asarray(timings.random_valid(0, args.batch), arm.params.t_max.dtype))[0]
  b = x.shape[0]  # padded to the device count

  variants, patches = [_compiled(arm, x, n, dt, {})], {}
  if args.dynamics == "mjx":
    variants.append(_compiled(arm, x, n, dt, {"forward": mjx.forward}))
    with tempfile.NamedTemporaryFile("w", suffix=".xml") as f:
      text = model.default_path(model.PAPER.asset).read_text()
      assert 'jacobian="sparse"' in text, "the MJCF no longer asks for the sparse mass matrix"
      f.write(text.replace('jacobian="sparse"', 'jacobian="dense"'))
      f.flush()
      variants.append(_compiled(pitchjax.load_model(path=f.name, dynamics="mjx"), x, n, dt, {}))
  steps = _STEPS[args.dynamics]
  for _, patch in steps:
    patches = {**patches, **patch}
    variants.append(_compiled(arm, x, n, dt, patches))
  times = results.best_interleaved([lambda fn=fn: jax.block_until_ready(fn(x)) for fn, _ in variants], args.repeats)
  full, ablated = times[0], times[-len(steps) :]
  full_compile = variants[0][1]
  saved = -np.diff([full, *ablated])
  rows = [(label, t) for (label, _), t in zip(steps, saved, strict=True)]
  rows.append(("what is left: the scan, the RK4 arithmetic", ablated[-1]))
  us = 1e6 / (b * (n + arm.n_timings))  # s per batch -> us per step (the regular ones and the switches') per rollout
  variants_note = ""
  if args.dynamics == "mjx":
    whole_forward, dense = times[1:3]
    variants_note = (
      f"; with MJX's dense mass matrix instead of the sparse one: {dense * us:.2f} us ({dense / full:.2f}x); with "
      "the whole `mjx.forward` (its stages for passive forces, collisions, actuators, tendons, constraints, sensors "
      f"and cameras, none of which this model has) instead of `sim._forward`: {whole_forward * us:.2f} us "
      f"({whole_forward / full:.2f}x)"
    )

  results.write_table(
    out,
    [
      "# Where a rollout step's time goes (benchmarks/step_profile.py)",
      "",
      results.header(),
      f"{args.dynamics} dynamics, "
      f"batch {b}, {arm.params.t_max.dtype}, {problem.integrator} {n + arm.n_timings} steps, best of {args.repeats}, "
      "interleaved. "
      "Each row: what taking that piece out of the rollout (on top of the rows above it) saved.",
      "",
      f"Whole rollout: {full * 1e3:.1f} ms a batch ({full_compile:.1f} s to compile), {full * us:.2f} us per step "
      f"per rollout{variants_note}.",
      "",
      "| piece | us per step per rollout | share |",
      "| --- | --- | --- |",
      *(f"| {label} | {t * us:.2f} | {t / full:.0%} |" for label, t in rows),
    ],
  )


if __name__ == "__main__":
  main()
