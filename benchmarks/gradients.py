"""The gradient through the rollout: against central differences as the smoothing width shrinks, its cost and memory.

For each activation edge width (0 is the exact law, whose derivative is
one-sided where an MTG switches exactly at a step boundary, at a bound, or
where t_on == t_off, as in Table IV):

* how far the smoothed model's ball velocity moves from the exact one (the
  problem that smoothing changes), at Table IV's timings and at a random point;
* the relative error of ``jax.grad`` of v_x against central differences of the
  same smoothed model, with steps h = 1e-6 s and 1e-4 s (float64).

Then, in the default precision, the gradient of a batch against its forward
rollout: compile and run time, and the temporary memory XLA plans, in forward
mode (the gradient methods') and in reverse mode, with the per-step
rematerialization of ``pitchjax.sim.rollout`` and without it.

    python benchmarks/gradients.py [--out benchmarks/results/gradients.md]
"""

import argparse
import contextlib
import time
from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np

import pitchjax
from pitchjax import devices, loads, objective, paper, results, sim, timings

WIDTHS = (0.0, 1e-5, 1e-4, 2.5e-4, 5e-4, 1e-3, 2e-3)  # s
STEPS = (1e-6, 1e-4)  # s


def width_study(points):
  """Rows (point, width, v_x, v_x change vs exact, FD error per step); float64."""
  with jax.enable_x64(True):
    arm = pitchjax.load_model()
    n_steps, dt = sim.steps(paper.DURATION, sim.DEFAULT_DT)

    # The raw rollout, not pitchjax.sensitivity: the study needs the gradient at
    # width 0, which the API refuses (it is one-sided at the optimum).
    def vx(x, width):
      return sim.rollout(arm, x, n_steps, dt, sim.DEFAULT_INTEGRATOR, width).ball_vel[-1, 0]

    grad = jax.jit(jax.grad(vx))
    batched = jax.jit(jax.vmap(vx, in_axes=(0, None)))
    rows = []
    for name, x in points.items():
      x = jnp.asarray(x, jnp.float64)
      exact = float(batched(x[None], 0.0)[0])
      for width in WIDTHS:
        g = np.asarray(grad(x, width))
        errors = []
        for h in STEPS:
          e = h * np.eye(x.size)
          f = np.asarray(batched(jnp.concatenate([x + e, x - e]), width))
          fd = (f[: x.size] - f[x.size :]) / (2 * h)
          errors.append(np.linalg.norm(g - fd) / np.linalg.norm(fd))
        value = float(batched(x[None], width)[0])
        rows.append((name, width, value, (value - exact) / exact, errors))
        print(rows[-1], flush=True)
  return rows


def cost_and_memory(batch):
  """The forward rollout of ``Problem`` and its gradient in each mode at a batch: compile and best run time (s),
  XLA's temporary memory (bytes).

  Reverse mode with the per-step rematerialization of ``sim.rollout`` (its
  default) and without; forward mode, what the gradient methods use
  (``objective.GRADIENT_MODES``), does not rematerialize.
  """
  arm = pitchjax.load_model()
  problem = objective.Problem(arm)
  x, _ = devices.shard(jnp.asarray(timings.random_valid(0, batch), arm.params.t_max.dtype))  # as Problem splits it
  limits, _ = devices.shard(jnp.full((batch, loads.SIZE), jnp.inf, x.dtype))
  width = jnp.asarray(pitchjax.mtg.DEFAULT_WIDTH, x.dtype)
  fwd = problem._eval.lower(x, limits).compile()
  jax.block_until_ready(fwd(x, limits))
  forward_s = results.best_of(lambda: jax.block_until_ready(fwd(x, limits)), 3)
  out = {}
  for label, mode, remat in (
    ("forward mode (default)", "forward", True),
    ("reverse mode, rematerialized per step", "reverse", True),
    ("reverse mode, not rematerialized", "reverse", False),
  ):
    # Without remat: jax.checkpoint made the identity while the rollout is traced.
    with contextlib.nullcontext() if remat else mock.patch.object(jax, "checkpoint", lambda f, **kw: f):
      args = (arm, problem.n_steps, problem.dt, problem.integrator, problem.cost, (), None, mode)
      t0 = time.perf_counter()
      grad = objective._gradient_evaluator.__wrapped__(*args).lower(x, limits, width).compile()
      compile_s = time.perf_counter() - t0
    jax.block_until_ready(grad(x, limits, width))
    out[label] = {
      "compile_s": compile_s,
      "gradient_s": results.best_of(lambda grad=grad: jax.block_until_ready(grad(x, limits, width)), 3),
      "gradient_bytes": grad.memory_analysis().temp_size_in_bytes,
    }
    print(label, out[label], flush=True)
  return forward_s, out


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--batch", type=int, default=8)
  parser.add_argument("--out", default="benchmarks/results/gradients.md")
  args = parser.parse_args()
  points = {
    "Table IV": timings.as_array(pitchjax.paper_timings()),
    "random": timings.random_valid(3, 1)[0],
  }
  rows = width_study(points)
  lines = [
    "# Gradients through the rollout (benchmarks/gradients.py)",
    "",
    results.header(),
    f"Rollout: the default ({sim.DEFAULT_INTEGRATOR}, {sim.DEFAULT_DT * 1e3:g} ms steps).",
    "",
    "## The smoothing width (float64)",
    "",
    "v_x change: the smoothed model's v_x against the exact law's (width 0). FD error: "
    "|grad - FD| / |FD| over the 14 timings, central differences of the same smoothed model.",
    "",
    "| point | width (ms) | v_x (m/s) | v_x change | " + " | ".join(f"FD error, h = {h:g} s" for h in STEPS) + " |",
    "| --- | --- | --- | --- | " + " | ".join("---" for _ in STEPS) + " |",
  ]
  for name, width, value, change, errors in rows:
    lines.append(
      f"| {name} | {width * 1e3:g} | {value:.4f} | {change:+.3%} | " + " | ".join(f"{e:.1e}" for e in errors) + " |"
    )
  forward_s, cost = cost_and_memory(args.batch)
  lines += [
    "",
    f"## Cost and memory (default precision, batch {args.batch})",
    "",
    f"The forward rollout (`Problem.eval`): {forward_s * 1e3:.1f} ms. Temporary memory: what XLA plans for the "
    "compiled program on each device (`memory_analysis().temp_size_in_bytes`; the batch is split over "
    f"{jax.device_count()} devices).",
    "",
    "| gradient | compile (s) | run (ms) | run / forward | temp (MiB) | temp per rollout (MiB) |",
    "| --- | --- | --- | --- | --- | --- |",
  ]
  per_device = args.batch / jax.device_count()
  for label, c in cost.items():
    lines.append(
      f"| {label} | {c['compile_s']:.1f} | {c['gradient_s'] * 1e3:.1f} | {c['gradient_s'] / forward_s:.1f} | "
      f"{c['gradient_bytes'] / 2**20:.1f} | {c['gradient_bytes'] / 2**20 / per_device:.2f} |"
    )
  results.write_table(args.out, lines)


if __name__ == "__main__":
  main()
