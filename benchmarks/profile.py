"""Where a rollout step's time goes: each stage of the dynamics timed on its own, batched.

Every stage is jitted and vmapped over the same batch of random states, and
timed as the difference between the pipeline up to it and the pipeline before
it (so XLA cannot drop work whose result nobody reads).  The stages are the ones
``mjx.forward`` runs for this model, then the pieces pitchjax adds: the MTG
torques and the ball's velocity (``J(q) qdot``).  Last, a whole RK4 step as the
rollout runs it (four stages in a scan) and the rollout divided by its steps,
which adds the scan carry.

    python benchmarks/profile.py [--batch 512] [--out benchmarks/results/profile.md]
"""

import argparse
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import forward, smooth

import pitchjax
from pitchjax import devices, mtg, objective, results, sim, timings


def _best_time(fn, args, repeats=5):
  jax.block_until_ready(fn(*args))
  return results.best_of(lambda: jax.block_until_ready(fn(*args)), repeats)


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--batch", type=int, default=512)
  parser.add_argument("--out", default="benchmarks/results/profile.md")
  args = parser.parse_args()
  arm = pitchjax.load_model()
  m, params = arm.mjx_model, arm.params
  d0 = mjx.make_data(arm.mj_model)
  b = args.batch
  rng = np.random.default_rng(0)
  q = jnp.asarray(rng.uniform(-1, 1, (b, 5)), jnp.float32)
  qdot = jnp.asarray(rng.uniform(-20, 20, (b, 5)), jnp.float32)
  x = jnp.asarray(timings.random_valid(0, b), jnp.float32)
  q, qdot, x = (devices.shard(a)[0] for a in (q, qdot, x))

  def data(q, qdot):
    return d0.replace(qpos=q, qvel=qdot, qfrc_applied=jnp.ones_like(q))

  # mjx.forward's calls, in its order; the no-ops for this model (actuators,
  # tendons, sensors, constraints) are left to the "full forward" row.
  pipeline = [
    ("kinematics", smooth.kinematics),
    ("com_pos", smooth.com_pos),
    ("camlight", smooth.camlight),
    ("crb (inertia)", smooth.crb),
    ("factor_m", smooth.factor_m),
    ("com_vel", smooth.com_vel),
    ("passive", lambda m, d: forward.passive.passive(m, d)),
    ("rne (bias forces)", smooth.rne),
    ("solve_m", lambda m, d: forward.fwd_acceleration(m, d)),
  ]

  def upto(k):
    def fn(q, qdot):
      d = data(q, qdot)
      for _, f in pipeline[:k]:
        d = f(m, d)
      return d

    return jax.jit(jax.vmap(fn))

  rows, before = [], 0.0
  for k, (name, _) in enumerate(pipeline, start=1):
    t = _best_time(upto(k), (q, qdot))
    rows.append((name, t - before))
    before = t
  full = _best_time(jax.jit(jax.vmap(lambda q, qdot: mjx.forward(m, data(q, qdot)))), (q, qdot))
  rows.append(("rest of mjx.forward (no-ops here)", full - before))
  torques = jax.jit(jax.vmap(lambda q, qdot, x: mtg.joint_torques(params, 0.01, sim.DEFAULT_DT, q, qdot, x[:7], x[7:])))
  rows.append(("MTG torques", _best_time(torques, (q, qdot, x))))
  kin = jax.jit(jax.vmap(lambda q, qdot: smooth.com_pos(m, smooth.kinematics(m, data(q, qdot)))))
  ball = jax.jit(jax.vmap(lambda q, qdot: sim._ball(arm, smooth.com_pos(m, smooth.kinematics(m, data(q, qdot))))))
  rows.append(("ball velocity J(q) qdot", _best_time(ball, (q, qdot)) - _best_time(kin, (q, qdot))))
  evaluations = 4  # RK4
  per_eval = sum(t for _, t in rows)

  problem = objective.Problem(arm)
  rollout = jax.jit(jax.vmap(functools.partial(sim.rollout, arm, n_steps=problem.n_steps, dt=problem.dt)))
  per_step = _best_time(rollout, (x,)) / problem.n_steps

  env = results.environment()
  lines = [
    "# Where a step's time goes (benchmarks/profile.py)",
    "",
    f"Device: {env['device']['kind']} ({env['device']['platform']}) x {env['device']['count']}; "
    f"jax {env['versions']['jax']}, mujoco-mjx {env['versions']['mujoco-mjx']}. Batch {b}, float32, "
    "each stage jitted and vmapped alone (best of 5), per batch element.",
    "",
    "| stage (one dynamics evaluation) | us per element | share |",
    "| --- | --- | --- |",
    *(f"| {name} | {t / b * 1e6:.2f} | {t / per_eval:.0%} |" for name, t in rows),
    f"| sum: one dynamics evaluation | {per_eval / b * 1e6:.2f} | 100% |",
    "",
    f"A rollout step (RK4: {evaluations} evaluations, in the rollout's scan): {per_step / b * 1e6:.2f} us per element, "
    f"{per_step / (evaluations * per_eval):.2f}x the sum of {evaluations} stand-alone evaluations.",
  ]
  results.write_table(args.out, lines)


if __name__ == "__main__":
  main()
