"""The searches side by side on three problems, over seeds: how often each reaches the best known, at what cost.

Methods (``METHODS``): MATLAB's PSO and pattern search (``--preset matlab``),
the default search, the augmented Lagrangian's gradient descent from random
starts and from the best of a sample, the default's swarms polished by it,
and many small CMA-ES runs (pycma) polished by pattern search, free, holding
internal rotation off (``Config.held_off``) or reading short windows as off
(``Config.off_window``).  Problems (``PROBLEMS``):
the paper's v_x, the fastest strike (``--objective strike``) and v_x under
``--max-elbow-varus 90``.  Each run is ``pitchjax.optimize`` of the method's
configuration with the problem's settings and a seed, one JSON line appended
to ``--log`` as it ends (a study stopped and started again skips what it has).

Cost is counted in rollout-equivalents: the rollouts, and each linearization
(values and derivatives of a point, ``Problem.linearize``) at its price in
rollouts measured at the start of this run on this machine (a batch of 16, the gradient stage's
linearizations, linearized over the same batch rolled out, compiled, best of three).  A hit is
a feasible run within 1 % of the problem's best known v_x: the best feasible
point any run has found (``benchmarks/results/best_known*.json``, replaced when
a run beats it; check a new one in MuJoCo C at 1e-5 s with ``benchmarks/constraints_check.py``).

Writes the tables (``--out``) and the figure (``--figure``: per problem, the
median and the spread over seeds of the best feasible v_x against
rollout-equivalents, a line per method).

    python benchmarks/pso_vs_gradient.py [--seeds 10] [--problems vx,strike,varus90] [--methods ...] [--quick]
"""

import argparse
import json
import pathlib
import time

import jax
import numpy as np
from matplotlib import pyplot as plt

import pitchjax
from pitchjax import objective, results, solve, timings

_HERE = pathlib.Path(__file__).resolve().parent
RESULTS = _HERE / "results"

# Each method: a preset and its overrides.
METHODS = {
  "matlab": ("matlab", {}),
  "default": ("default", {}),
  "gradient": ("default", {"method": "gradient", "initial_sample": 0, "starts": 16, "gradient_iterations": 40}),
  "sample+gradient": ("default", {"method": "sample+gradient", "starts": 16, "gradient_iterations": 40}),
  "pso+gradient": ("default", {"method": "pso+gradient", "starts": 3, "gradient_iterations": 40}),
  "cmaes": ("cmaes", {}),
  "cmaes-ir-off": ("cmaes", {"held_off": ("IR",)}),  # the CMA-ES runs told to hold internal rotation off
  # The CMA-ES runs reading a window under 5 % (3 ms of the paper's 60) or 2 % of the duration as off.
  "cmaes-off-0.05": ("cmaes", {"off_window": 0.05}),
  "cmaes-off-0.02": ("cmaes", {"off_window": 0.02}),
}
# A method told something of one problem's answer runs on that problem alone (the best known under the varus limit
# leaves internal rotation off; the other two need it).
ONLY = {"cmaes-ir-off": ("varus90",)}
# Each problem: its settings and the file of its best known point.
PROBLEMS = {
  "vx": ({}, "best_known.json"),
  "strike": ({"objective": "strike"}, "best_known_strike.json"),
  "varus90": ({"load_limits": {"elbow_varus": 90.0}}, "best_known_varus90.json"),
}
# --quick: every method and problem at a budget that runs in a few minutes (CI's notebook, the smoke test).
QUICK = {
  "swarm_size": 10,
  "max_iterations": 6,
  "restarts": 2,
  "initial_sample": 40,
  "starts": 2,
  "gradient_iterations": 3,
  "polish": 1,
  "initial_mesh_size": 1 / 64,
}
HIT = 0.01  # a hit: within 1 % of the best known


def runs_on(method: str, problem: str) -> bool:
  """Whether ``method`` is run on ``problem`` (``ONLY``)."""
  return problem in ONLY.get(method, (problem,))


def config(method: str, problem: str, seed: int, quick: bool = False) -> solve.Config:
  """The configuration of one run."""
  name, overrides = METHODS[method]
  settings, _ = PROBLEMS[problem]
  extra = {} if not quick else {k: v for k, v in QUICK.items() if not (k == "starts" and method == "pso+gradient")}
  if quick and method == "matlab":
    extra = {**extra, "initial_sample": 0, "restarts": 1}
  return solve.preset(name, **{**overrides, **settings, **extra, "seed": seed})


def price_batch(quick: bool = False) -> int:
  """The batch a linearization's price is measured at: the gradient runs' starts (16, or ``QUICK``'s), so that the
  measurement compiles no program the runs do not use."""
  return QUICK["starts"] if quick else METHODS["gradient"][1]["starts"]


def gradient_price(problem: objective.Problem, batch: int, repeats: int = 3) -> float:
  """A linearization's cost in rollouts: the time of a batch of ``batch`` linearized over one rolled out."""
  x = timings.random_valid(1, batch)
  jax.block_until_ready(problem.eval(x))
  jax.block_until_ready(problem.linearize(x))
  forward = results.best_of(lambda: jax.block_until_ready(problem.eval(x)), repeats)
  linear = results.best_of(lambda: jax.block_until_ready(problem.linearize(x)), repeats)
  return linear / forward


def run_one(arm, method, problem, seed, price, quick=False) -> dict:
  """One run's row: what it reached and what it cost (a linearization at ``price``, this run's), its convergence
  (rollouts, linearizations, best v_x)."""
  c = config(method, problem, seed, quick)
  t0 = time.perf_counter()
  r = solve.optimize(arm, c)
  wall = time.perf_counter() - t0
  curve = [(n, g, float(objective.forward_velocity(f, c.cost))) for _, _, f, n, _, g in r.history]
  return {
    "method": method,
    "problem": problem,
    "seed": seed,
    "vx": float(r.evaluation.ball_velocity[0]),
    "feasible": bool(objective.feasible_within_tolerance(r.evaluation)),
    "rollouts": r.n_rollouts,
    "gradients": r.n_gradients,
    "price": price,
    "quick": quick,
    "wall_time": wall,
    "timings": r.timings.to_dict(),
    "curve": curve,
    "device": _device(),
  }


def _device():
  d = results.environment()["device"]
  return f"{d['kind']} x {d['count']}"


def best_known(problem, rows, update):
  """The problem's best known v_x (its file's), replaced by a feasible run that beats it if ``update``."""
  path = RESULTS / PROBLEMS[problem][1]
  known = json.loads(path.read_text()) if path.exists() else None
  vx = known["ball_velocity_x"] if known else -np.inf
  better = [r for r in rows if r["problem"] == problem and r["feasible"] and r["vx"] > vx]
  if better and update:
    b = max(better, key=lambda r: r["vx"])
    doc = {
      "source": f"benchmarks/pso_vs_gradient.py, method {b['method']}, seed {b['seed']}, on {b['device']}",
      "ball_velocity_x": b["vx"],
      "timings": b["timings"],
    }
    results.write_json(path, doc)
    vx = b["vx"]
  return vx


def table(rows, problem, best, price) -> str:
  lines = [
    f"### {problem} (best known {best:.3f} m/s, `benchmarks/results/{PROBLEMS[problem][1]}`)",
    "",
    "| method | runs | feasible | hits (within 1 %) | v_x min / median / max (m/s) | rollout-equivalents median "
    "(min to max) | wall s median |",
    "| --- | --- | --- | --- | --- | --- | --- |",
  ]
  for method in METHODS:
    rs = [r for r in rows if r["problem"] == problem and r["method"] == method]
    if not rs:
      continue
    vx = np.array([r["vx"] if r["feasible"] else np.nan for r in rs])
    hits = sum(bool(r["feasible"] and r["vx"] >= (1 - HIT) * best) for r in rs)
    cost = np.array([_cost(r, price) for r in rs])
    spread = " / ".join(f"{v:.2f}" for v in np.nanpercentile(vx, [0, 50, 100])) if np.any(np.isfinite(vx)) else "none"
    lines.append(
      f"| {method} | {len(rs)} | {int(np.sum(np.isfinite(vx)))} | {hits}/{len(rs)} | {spread} | "
      f"{np.median(cost):.0f} ({cost.min():.0f} to {cost.max():.0f}) | {np.median([r['wall_time'] for r in rs]):.1f} |"
    )
  return "\n".join(lines)


def _price(row, price):
  """A linearization's price in rollouts for a row: the one its run measured (rows logged before it was kept:
  ``price``, this run's)."""
  return row.get("price", price)


def _cost(row, price):
  """A row's rollout-equivalents."""
  return row["rollouts"] + _price(row, price) * row["gradients"]


def figure(rows, problems, price, path):
  """Per problem, the best feasible v_x against rollout-equivalents: the median and the 10-90 % band over seeds (its
  90 % dotted), a run with no feasible point yet counting as the lowest (so that the median is monotone), a colour
  per method."""
  fig, axes = plt.subplots(1, len(problems), figsize=(5.5 * len(problems), 4.6), squeeze=False, constrained_layout=True)
  grid = np.geomspace(100, max(_cost(r, price) for r in rows), 80)
  for ax, problem in zip(axes[0], problems, strict=True):
    solved = False
    for color, method in enumerate(METHODS):
      rs = [r for r in rows if r["problem"] == problem and r["method"] == method]
      if not rs:
        continue
      curves = []
      for r in rs:
        spent = np.array([n + _price(r, price) * g for n, g, _ in r["curve"]], float)
        vx = np.fmax.accumulate(np.nan_to_num(np.array([v for *_, v in r["curve"]], float), nan=-np.inf))
        at = np.searchsorted(spent, grid, side="right") - 1
        curves.append(np.where(at >= 0, vx[np.maximum(at, 0)], -np.inf))
      # Order statistics without interpolation: -inf (nothing feasible yet) stays -inf, drawn as a gap.
      lo, mid, hi = (np.percentile(curves, q, axis=0, method="inverted_cdf") for q in (10, 50, 90))
      lo, mid, hi = (np.where(np.isfinite(v), v, np.nan) for v in (lo, mid, hi))
      ax.plot(grid, mid, color=f"C{color}", label=f"{method} ({len(rs)})", lw=1.4)
      ax.fill_between(grid, lo, hi, color=f"C{color}", alpha=0.15)
      ax.plot(grid, hi, color=f"C{color}", lw=0.8, ls=":")  # seen where the band's foot is a run with none feasible
      solved |= bool(np.any(np.isfinite(hi)))
    if not solved:
      ax.text(0.5, 0.5, "no run feasible", transform=ax.transAxes, ha="center", va="center", color="0.4")
    ax.set_xscale("log")
    ax.set_xlim(grid[0], grid[-1])
    ax.set_xlabel("rollout-equivalents")
    ax.set_ylabel("best feasible v_x (m/s)")
    ax.set_title(problem)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", title="method (runs): median, 10-90 % (90 % dotted)")
  fig.savefig(path, dpi=120)
  plt.close(fig)


def main():
  parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  parser.add_argument("--seeds", type=int, default=10)
  parser.add_argument("--first-seed", type=int, default=0)
  parser.add_argument("--problems", default=",".join(PROBLEMS))
  parser.add_argument("--methods", default=",".join(METHODS))
  parser.add_argument("--quick", action="store_true", help="small budgets: a smoke test of a few minutes")
  parser.add_argument("--log", default=str(RESULTS / "pso_vs_gradient.jsonl"))
  parser.add_argument("--out", default=str(RESULTS / "pso_vs_gradient.md"))
  parser.add_argument("--figure", default=str(RESULTS / "pso_vs_gradient.png"))
  args = parser.parse_args()
  problems, methods = args.problems.split(","), args.methods.split(",")
  for name, known in (("problem", PROBLEMS), ("method", METHODS)):
    unknown = set(problems if name == "problem" else methods) - set(known)
    if unknown:
      parser.error(f"unknown {name}(s): {', '.join(sorted(unknown))}; one of {', '.join(known)}")
  arm = pitchjax.load_model()
  batch = price_batch(args.quick)
  price = gradient_price(solve.objective_of(arm, config("default", "vx", 0)), batch)
  print(f"a linearization costs {price:.1f} rollouts here (batch {batch})", flush=True)
  log = pathlib.Path(args.log)
  rows = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
  rows = [r for r in rows if r.get("quick", False) == args.quick]  # a quick run neither skips nor joins a full one
  done = {(r["method"], r["problem"], r["seed"]) for r in rows}
  for problem in problems:
    for method in (m for m in methods if runs_on(m, problem)):
      for seed in range(args.first_seed, args.first_seed + args.seeds):
        if (method, problem, seed) in done:
          continue
        row = run_one(arm, method, problem, seed, price, args.quick)
        rows.append(row)
        with log.open("a") as f:
          f.write(json.dumps(row) + "\n")
        print(
          f"{problem} {method} seed {seed}: v_x {row['vx']:.3f} feasible {row['feasible']} "
          f"{row['rollouts']} rollouts {row['gradients']} linearizations {row['wall_time']:.1f} s",
          flush=True,
        )
  head = results.header()
  text = [
    "# The searches over seeds (benchmarks/pso_vs_gradient.py)",
    "",
    head,
    f"A linearization costs {price:.1f} rollouts here (batch {batch}, measured in this run); rollout-equivalents "
    "are the rollouts plus the linearizations at the price measured in the row's own run (kept in the log). A hit: "
    "feasible (within the report tolerance) and within 1 % of "
    "the problem's best known.",
    "",
  ]
  for problem in problems:
    best = best_known(problem, rows, update=not args.quick)
    text += [table(rows, problem, best, price), ""]
  pathlib.Path(args.out).write_text("\n".join(text))
  figure(rows, problems, price, args.figure)
  print("\n".join(text))


if __name__ == "__main__":
  main()
