"""Our PSO + pattern search against scipy's differential evolution, same objective, same rollouts.

For each seed, runs ``pitchjax.optimize`` with a preset (the paper's, ``matlab``,
unless ``--preset default``), then scipy's
``differential_evolution`` (vectorized: each generation is one batch through
``objective.Problem.eval``, as our swarm is) with a population of ``--popsize`` x
14 variables (7: 98, near MATLAB's swarm of 100; for 64 swarms side by side on a
GPU, 457: 6398, about their batch) and as many generations as our
run's rollouts allow, no polish.  Needs scipy (``pip install -e ".[bench]"``).

    python benchmarks/compare_de.py [--seeds 3] [--preset matlab|default] [--popsize 7]
        [--out benchmarks/results/compare_de.md]
"""

import argparse

import numpy as np
from scipy import optimize as scipy_optimize

import pitchjax
from pitchjax import objective, results, solve


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--seeds", type=int, default=3)
  parser.add_argument("--preset", choices=solve.PRESETS, default="matlab")
  parser.add_argument("--popsize", type=int, default=7, help="DE's population, per variable")
  parser.add_argument("--out", default="benchmarks/results/compare_de.md")
  args = parser.parse_args()
  arm = pitchjax.load_model()
  problem = objective.Problem(arm)
  members = args.popsize * problem.lower.size
  rows = []
  for seed in range(args.seeds):
    ours = solve.optimize(arm, solve.preset(args.preset, seed=seed))
    calls = {"rollouts": 0}

    def batch_cost(x, calls=calls):
      calls["rollouts"] += x.shape[1]
      return np.asarray(problem.eval(x.T).cost, dtype=float)

    de = scipy_optimize.differential_evolution(
      batch_cost,
      bounds=list(zip(problem.lower, problem.upper, strict=True)),
      popsize=args.popsize,
      maxiter=max(1, ours.n_rollouts // members - 1),
      tol=0,
      polish=False,
      seed=seed,
      vectorized=True,
      updating="deferred",
    )
    ev = problem.eval(de.x[None])
    rows.append(
      (
        seed,
        ours.n_rollouts,
        float(ours.evaluation.ball_velocity[0]),
        bool(objective.feasible_within_tolerance(ours.evaluation)),
        calls["rollouts"],
        float(ev.ball_velocity[0, 0]),
        bool(objective.feasible_within_tolerance(ev)[0]),
      )
    )
    print(rows[-1], flush=True)
  lines = [
    "# PSO + pattern search against scipy differential evolution (benchmarks/compare_de.py)",
    "",
    results.header(),
    f"Ours: the {args.preset} preset. Same objective "
    f"(-v_x with the constraint penalties), DE population {members}, generations to match our rollouts.",
    "",
    "| seed | ours: rollouts | ours: v_x (m/s) | feasible | DE: rollouts | DE: v_x (m/s) | feasible "
    "| ours - DE (m/s) |",
    "| --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  for seed, n, vx, ok, n_de, vx_de, ok_de in rows:
    lines.append(f"| {seed} | {n} | {vx:.3f} | {ok} | {n_de} | {vx_de:.3f} | {ok_de} | {vx - vx_de:+.3f} |")
  results.write_table(args.out, lines)


if __name__ == "__main__":
  main()
