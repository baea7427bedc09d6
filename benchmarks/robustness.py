"""How often does each configuration reach the best ball velocity found? Seeds x configurations.

For each configuration and seed, runs ``pitchjax.optimize`` and records v_x,
feasibility, rollouts, wall time and the device (one JSON line per run, appended to
``--log`` as it goes, so a long study can be stopped and resumed).  The table
(``--out``) gives, per configuration, the spread of v_x and the hit rate: the
seeds whose v_x is within 1 % of the best v_x found by any run, this study's
or another's: ``--best-known`` holds the best timings found so far (a result
file, which ``pitchjax simulate --timings`` reads), re-evaluated here and
replaced when a run of the study beats them.

    python benchmarks/robustness.py [--seeds 10] [--configs matlab,s400,r4]
"""

import argparse
import json
import pathlib

import numpy as np

import pitchjax
from pitchjax import objective, results, solve, timings

CONFIGS = {
  "matlab": {},
  "default": solve.DEFAULT,
  "s400": {"swarm_size": 400},
  "r4": {"restarts": 4},
  "s200r2": {"swarm_size": 200, "restarts": 2},
  "s1000": {"swarm_size": 1000},
  "s400r3": {"swarm_size": 400, "restarts": 3},
  "s400r4": {"swarm_size": 400, "restarts": 4},
  # Swarms of 100 started as the best of 5000 random timings, stopped on a looser stall test, then restarts.
  "i5k": {"initial_sample": 5000},
  "i5kr8t3": {"initial_sample": 5000, "restarts": 8, "function_tolerance": 1e-3},
  # Many swarms, side by side on a GPU: how many does a hit take, and how cheap can each swarm be?
  "i5kr64t3": {"initial_sample": 5000, "restarts": 64, "function_tolerance": 1e-3},
  "i5kr64t2": {"initial_sample": 5000, "restarts": 64, "function_tolerance": 1e-2},
  "i1kr64t3": {"initial_sample": 1000, "restarts": 64, "function_tolerance": 1e-3},
  "s50i2.5kr128t3": {"swarm_size": 50, "initial_sample": 2500, "restarts": 128, "function_tolerance": 1e-3},
  # Once the torque limits were read at every evaluation (issue 18): more swarms, or longer ones.
  "i5kr256t3": {"initial_sample": 5000, "restarts": 256, "function_tolerance": 1e-3, "parallel_swarms": 64},
  "i5kr64t4": {"initial_sample": 5000, "restarts": 64, "function_tolerance": 1e-4},
  "i5kr256t4": {"initial_sample": 5000, "restarts": 256, "function_tolerance": 1e-4, "parallel_swarms": 64},
  # Issue 21: swarms that cross infeasible ground (an exact penalty of p m/s per unit of violation), smaller
  # samples, a looser stall test, and pattern search from the best k swarms' ends (one per basin).
  "p1i2kr10t3": {"penalty": 1.0, "initial_sample": 2000, "restarts": 10, "function_tolerance": 1e-3},
  "p03i2kr10t3k3": {"penalty": 0.3, "initial_sample": 2000, "restarts": 10, "function_tolerance": 1e-3, "polish": 3},
  # The default with more swarms, side by side on a GPU: how many does 9/10 within 1 % of 27.149 m/s take?
  "p03i2kr20t3k3": {
    "penalty": 0.3,
    "initial_sample": 2000,
    "restarts": 20,
    "function_tolerance": 1e-3,
    "polish": 3,
    "parallel_swarms": 20,
  },
  "p03i2kr40t3k3": {
    "penalty": 0.3,
    "initial_sample": 2000,
    "restarts": 40,
    "function_tolerance": 1e-3,
    "polish": 3,
    "parallel_swarms": 40,
  },
  "p03i2kr80t3k3": {
    "penalty": 0.3,
    "initial_sample": 2000,
    "restarts": 80,
    "function_tolerance": 1e-3,
    "polish": 3,
    "parallel_swarms": 40,
  },
  "p03i2kr160t3k3": {
    "penalty": 0.3,
    "initial_sample": 2000,
    "restarts": 160,
    "function_tolerance": 1e-3,
    "polish": 3,
    "parallel_swarms": 40,
  },
  "p03i2kr320t3k3": {
    "penalty": 0.3,
    "initial_sample": 2000,
    "restarts": 320,
    "function_tolerance": 1e-3,
    "polish": 3,
    "parallel_swarms": 40,
  },
}


def _restart(stage):
  """A PSO stage's restart (``"pso 3/64"``: 3): the swarms in restart order, not in the order they stopped."""
  name = stage["method"]
  return int(name.split()[1].split("/")[0]) if name.startswith("pso ") else 0


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--seeds", type=int, default=10)
  parser.add_argument("--configs", default="matlab,s400,r4")
  parser.add_argument("--log", default="benchmarks/results/robustness.jsonl")
  parser.add_argument("--out", default="benchmarks/results/robustness.md")
  parser.add_argument("--best-known", default="benchmarks/results/best_known.json")
  parser.add_argument("--previous-best", default=None, help="a result file: also count the hits within 1 %% of it")
  args = parser.parse_args()
  log = pathlib.Path(args.log)
  done = {(r["config"], r["seed"]) for r in map(json.loads, log.read_text().splitlines())} if log.exists() else set()
  arm = pitchjax.load_model()
  env = results.environment()
  device = f"{env['device']['kind']} x {env['device']['count']}, jax {env['versions']['jax']}, {arm.dynamics} dynamics"
  for name in args.configs.split(","):
    for seed in range(args.seeds):
      if (name, seed) in done:
        continue
      r = solve.optimize(arm, solve.preset("matlab", seed=seed, **CONFIGS[name]))
      row = {
        "config": name,
        "seed": seed,
        "device": device,
        "vx": float(r.evaluation.ball_velocity[0]),
        "feasible": bool(r.evaluation.feasible),
        "rollouts": r.n_rollouts,
        "wall_time": r.wall_time,
        "pso_vx": [-s["best_cost"] for s in sorted(r.stages, key=_restart) if s["method"].startswith("pso")],
        "timings": np.concatenate([r.timings.t_on, r.timings.t_off]).tolist(),
      }
      print(row, flush=True)
      with log.open("a") as f:
        f.write(json.dumps(row) + "\n")
  rows = [json.loads(line) for line in log.read_text().splitlines()]
  known_path = pathlib.Path(args.best_known)
  known = json.loads(known_path.read_text()) if known_path.exists() else None
  known_x = [timings.as_array(timings.load(known_path)).tolist()] if known else []
  # Feasibility as reported: every run's optimum (and the best known) re-evaluated in one batch,
  # within the report tolerance.
  ev = objective.Problem(arm).eval(np.array([r["timings"] for r in rows] + known_x))
  ok = objective.feasible_within_tolerance(ev)
  for r, feasible in zip(rows, ok[: len(rows)], strict=True):
    r["feasible"] = bool(feasible)
  top = max((r for r in rows if r["feasible"]), key=lambda r: r["vx"])
  known_vx = float(ev.ball_velocity[-1, 0]) if known and ok[-1] else -np.inf
  if top["vx"] > known_vx:
    known = {
      "source": f"benchmarks/robustness.py, configuration {top['config']} {CONFIGS.get(top['config'])}, "
      f"seed {top['seed']}, on {top['device']}",
      "ball_velocity_x": top["vx"],
      "timings": timings.split(np.array(top["timings"])).to_dict(),
    }
    results.write_json(known_path, known)
  best = max(top["vx"], known_vx)
  previous = None
  if args.previous_best:
    previous = float(
      objective.Problem(arm).eval(timings.as_array(timings.load(args.previous_best))[None]).ball_velocity[0, 0]
    )
  run_devices = sorted({r["device"] for r in rows})
  lines = [
    "# Robustness over seeds (benchmarks/robustness.py)",
    "",
    f"Runs on: {', '.join(run_devices)}. Re-evaluated (feasibility, the best known) on: {device}, "
    f"mujoco-mjx {env['versions']['mujoco-mjx']}. "
    "Each run: PSO (MATLAB rules, the configuration's swarm size, restarts and search cost), then pattern search "
    "from the best swarm's end (or the best k, one per basin), by the paper's cost. Best v_x found by any run: "
    f"{best:.3f} m/s ({known['source']}; its timings in {known_path.name}); a hit is a run within 1 % of it, "
    f"feasible within {objective.REPORT_TOLERANCE} (deg, N m, ms).",
    "",
    "| configuration | runs | feasible | v_x min / median / max (m/s) | hits | swarms within 1 % | rollouts (median) "
    "| wall s (median) |"
    + (f" hits within 1 % of {pathlib.Path(args.previous_best).name} ({previous:.3f}) |" if previous else ""),
    "| --- | --- | --- | --- | --- | --- | --- | --- |" + (" --- |" if previous else ""),
  ]
  runs = {name: rs for name in CONFIGS if (rs := [r for r in rows if r["config"] == name])}
  for name, rs in runs.items():
    vx = np.array([r["vx"] for r in rs])
    hits = sum(r["feasible"] and r["vx"] >= 0.99 * best for r in rs)
    swarms = [v for r in rs for v in r["pso_vx"]]  # each swarm's best feasible, before pattern search
    swarm_hits = sum(v >= 0.99 * best for v in swarms)
    lines.append(
      f"| {name} {CONFIGS[name] or '(MATLAB defaults)'} | {len(rs)} | {sum(r['feasible'] for r in rs)} | "
      f"{vx.min():.2f} / {np.median(vx):.2f} / {vx.max():.2f} | {hits}/{len(rs)} | {swarm_hits}/{len(swarms)} | "
      f"{np.median([r['rollouts'] for r in rs]):.0f} | {np.median([r['wall_time'] for r in rs]):.1f} |"
      + (f" {sum(r['feasible'] and r['vx'] >= 0.99 * previous for r in rs)}/{len(rs)} |" if previous else "")
    )
  lines += [
    "",
    "Fewer restarts, read from the same runs. Restart r's swarm draws from its own key, so a run of k restarts "
    "holds the first k swarms of a run of more (exactly, one after another on a CPU; up to round-off side by side). "
    "Counted here: the runs with one of their first k swarms within 1 % before pattern search, which only refines, "
    "so a lower bound on the hits of k restarts.",
    "",
    "| configuration | runs with a hit among the first k swarms |",
    "| --- | --- |",
  ]
  for name, rs in runs.items():
    n = min(len(r["pso_vx"]) for r in rs)
    if n < 2:
      continue
    cells = [f"k={k}: {sum(max(r['pso_vx'][:k]) >= 0.99 * best for r in rs)}/{len(rs)}" for k in _powers_of_two(n)]
    lines.append(f"| {name} | {', '.join(cells)} |")
  results.write_table(args.out, lines)


def _powers_of_two(n):
  """1, 2, 4, ... up to n, and n."""
  return sorted({2**i for i in range(n.bit_length()) if 2**i <= n} | {n})


if __name__ == "__main__":
  main()
