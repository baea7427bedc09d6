"""PSO, PSO + pattern search, multi-start gradient descent and PSO + gradient on the same model and seeds.

Each method runs through ``pitchjax.optimize`` with the same seeds.  Costs are
counted in rollouts: a gradient evaluation at the cost measured in this run
(the time of a batch of gradients over the time of a batch of forward rollouts
of the same size, steady state).  Compile time is measured apart: every batch
shape the methods use is compiled first, so the timed runs that follow compile
nothing.

Writes a markdown table (``--out``) and a convergence plot (``--plot``: best
ball velocity toward the batter against wall time and against rollouts, one
line per method and seed).  Runs on whatever device JAX sees first.

    python benchmarks/pso_vs_gradient.py [--seeds 3] [--quick]
"""

import argparse
import pathlib

import jax
import numpy as np
from matplotlib import pyplot as plt

import pitchjax
from pitchjax import objective, plots, results, solve, timings

METHODS = ("pso", "pso+patternsearch", "gradient", "pso+gradient")
# The budgets: "full" is the default configuration's, "quick" a smoke test of a minute or two.
BUDGETS = {
  "full": {"swarm_size": 100, "max_iterations": 2800, "starts": 8, "gradient_iterations": 200},
  "quick": {
    "swarm_size": 8,
    "max_iterations": 4,
    "restarts": 1,
    "initial_sample": 0,
    "polish": 1,
    "budget": 1000,  # pattern search from a small swarm's end would poll thousands of times
    "starts": 1,
    "gradient_iterations": 4,
  },
}


def compile_all(problem, config):
  """Compiles every batch the methods evaluate; returns the seconds for each, by name."""
  forward = {config.swarm_size, 2 * timings.SIZE, config.starts, 1}  # PSO, a poll, gradient starts, one point
  out = {}
  for b in sorted(forward):
    out[f"forward x{b}"] = results.best_of(
      lambda b=b: jax.block_until_ready(problem.eval(timings.random_valid(0, b))), 1
    )
  for b in sorted({config.starts, 1}):
    x = timings.random_valid(0, b)
    out[f"gradient x{b}"] = results.best_of(lambda x=x: jax.block_until_ready(problem.value_and_grad(x)), 1)
  return out


def gradient_cost_in_rollouts(problem, k, repeats=3):
  """Time of K gradients over the time of K forward rollouts, compiled, best of ``repeats``."""
  x = timings.random_valid(1, k)
  forward = results.best_of(lambda: jax.block_until_ready(problem.eval(x)), repeats)
  backward = results.best_of(lambda: jax.block_until_ready(problem.value_and_grad(x)), repeats)
  return backward / forward


def run(seeds, budget):
  """Every method on every seed; returns (rows, gradient cost in rollouts, compile seconds by batch)."""
  arm = pitchjax.load_model()
  config = solve.preset("default", **budget)
  problem = solve.objective_of(arm, config)  # the program the methods run, compiled once
  compile_s = compile_all(problem, config)
  ratio = gradient_cost_in_rollouts(problem, config.starts)
  rows = []
  for seed in range(seeds):
    for method in METHODS:
      r = solve.optimize(arm, config, method=method, seed=seed)
      cost = r.n_rollouts + ratio * r.n_gradients
      curve = [(n + ratio * _gradients_until(r, i), t, c) for i, (_, _, c, n, t) in enumerate(r.history)]
      n, t, c = np.array(curve).T
      rows.append(
        {
          "method": method,
          "seed": seed,
          "objective": float(r.evaluation.cost),
          "vx": float(r.evaluation.ball_velocity[0]),
          "speed": float(np.linalg.norm(r.evaluation.ball_velocity)),
          "feasible": bool(objective.feasible_within_tolerance(r.evaluation)),
          "rollouts": r.n_rollouts,
          "gradients": r.n_gradients,
          "cost": cost,
          "wall_time": r.wall_time,
          "x": np.concatenate([r.timings.t_on, r.timings.t_off]),
          # Best feasible v_x so far (NaN while none) against rollouts (gradients at their cost) and wall s.
          "curve": (n, t, objective.forward_velocity(c, config.cost)),
        }
      )
      print(f"{method:18} seed {seed}: v_x {rows[-1]['vx']:.3f} m/s, {cost:.0f} rollouts, {r.wall_time:.1f} s")
  return rows, ratio, compile_s


def _gradients_until(result, i):
  """Gradient evaluations in ``result.history[: i + 1]``: each gradient iteration evaluates its starts."""
  done = [s for s, *_ in result.history[: i + 1]].count("gradient")
  return done * (result.config.starts if result.config.method == "gradient" else 1)


def table(rows, ratio, compile_s, budget):
  best = max(r["vx"] for r in rows if r["feasible"])
  lines = [
    "# PSO against gradient descent (benchmarks/pso_vs_gradient.py)",
    "",
    results.header(),
    f"Budget: {budget}; every other setting the default preset's.  A gradient costs {ratio:.1f} rollouts "
    f"(measured here: time of {budget['starts']} gradients / time of {budget['starts']} forward rollouts).",
    "Compile time, once per batch shape, before the timed runs: "
    + ", ".join(f"{m} {s:.0f} s" for m, s in compile_s.items())
    + ".",
    f"Best feasible v_x of any run: {best:.3f} m/s.  Distance: RMS difference of the 14 timings (ms) "
    "from the best run's.  In the plot, the methods that start with PSO share its run (same seed), so their "
    "lines coincide until their second stage, the last drawn on top.",
    "",
    "| method | seed | v_x (m/s) | speed (m/s) | feasible | rollouts | gradients | cost (rollouts) | wall (s) "
    "| distance to best (ms) |",
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  x_best = next(r["x"] for r in rows if r["vx"] == best)
  for r in rows:
    distance = 1e3 * np.sqrt(np.mean((r["x"] - x_best) ** 2))
    lines.append(
      f"| {r['method']} | {r['seed']} | {r['vx']:.3f} | {r['speed']:.3f} | {r['feasible']} | {r['rollouts']} "
      f"| {r['gradients']} | {r['cost']:.0f} | {r['wall_time']:.1f} | {distance:.1f} |"
    )
  lines += ["", "| method | v_x median (m/s) | v_x best (m/s) | cost median (rollouts) | wall median (s) |"]
  lines += ["| --- | --- | --- | --- | --- |"]
  for method in METHODS:
    mine = [r for r in rows if r["method"] == method]
    vx = [r["vx"] for r in mine if r["feasible"]]
    summary = f"{np.median(vx):.3f} | {np.max(vx):.3f}" if vx else "none feasible | none feasible"
    lines.append(
      f"| {method} | {summary} | {np.median([r['cost'] for r in mine]):.0f} "
      f"| {np.median([r['wall_time'] for r in mine]):.1f} |"
    )
  return lines


def plot(rows, path):
  colors = dict(zip(METHODS, ("tab:blue", "tab:orange", "tab:green", "tab:red"), strict=True))
  curves = [(r["method"] if r["seed"] == 0 else None, colors[r["method"]], *r["curve"]) for r in rows]
  fig = plots.best_so_far(
    curves,
    "Convergence of each method: best ball velocity toward the batter so far",
    "method (a line per seed)",
    "rollouts (a gradient at its measured cost)",
    "wall time (s, compiled)",
  )
  fig.savefig(path, dpi=120)
  plt.close(fig)


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--seeds", type=int, default=3)
  parser.add_argument("--quick", action="store_true", help="a small budget, for a smoke test")
  parser.add_argument("--out", default="benchmarks/results/pso_vs_gradient.md")
  parser.add_argument("--plot", default="benchmarks/results/pso_vs_gradient.png")
  args = parser.parse_args(argv)
  budget = BUDGETS["quick" if args.quick else "full"]
  rows, ratio, compile_s = run(args.seeds, budget)
  results.write_table(args.out, table(rows, ratio, compile_s, budget))
  pathlib.Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
  plot(rows, args.plot)
  return rows


if __name__ == "__main__":
  main()
