"""Wall time of the default ``pitchjax optimize`` run: fresh process, warm compilation cache, compiled.

Three measurements of the same run (the ``--preset``, the default's unless
told, and ``--seed``):
* the console script in a fresh process with an empty compilation cache (what
  a first-time user waits);
* the console script again, in a fresh process, with the cache the first run
  filled (every later run from the command line);
* ``pitchjax.optimize`` called twice in this process: the first call compiles,
  the second runs compiled programs only (a notebook's second run).

    python benchmarks/default_run.py [--preset default] [--seed 0] [--kernel xla] [--search-loop host]
        [--console-only] [--out benchmarks/results/default_run.md]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import pitchjax
from pitchjax import objective, results, solve


def _console(preset, seed, kernel, loop, cache, out):
  """Runs ``pitchjax optimize`` in a fresh process; its wall time (s) and result document."""
  env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
  env["XDG_CACHE_HOME"] = cache
  t0 = time.perf_counter()
  cmd = ["optimize", "--preset", preset, "--seed", str(seed), "--kernel", kernel, "--search-loop", loop, "--out", out]
  subprocess.run(
    [sys.executable, "-c", "from pitchjax import cli; cli.run()", *cmd],
    env=env,
    check=True,
    stdout=subprocess.DEVNULL,
  )
  wall = time.perf_counter() - t0
  with open(os.path.join(out, "result.json")) as f:
    return wall, json.load(f)


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--preset", choices=solve.PRESETS, default="default")
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--out", default="benchmarks/results/default_run.md")
  parser.add_argument("--kernel", choices=objective.KERNELS, default="xla", help="how the search's batches roll out")
  parser.add_argument("--search-loop", choices=solve.SEARCH_LOOPS, default="host", help="where the swarms' loop runs")
  parser.add_argument("--console-only", action="store_true", help="only the two console-script runs")
  args = parser.parse_args()
  rows = []
  with tempfile.TemporaryDirectory() as tmp:
    cache = os.path.join(tmp, "cache")
    for label in ("console script, fresh process, empty cache", "console script, fresh process, warm cache"):
      run = os.path.join(tmp, label[-10:].replace(" ", "_"))
      wall, doc = _console(args.preset, args.seed, args.kernel, args.search_loop, cache, run)
      rows.append((label, wall, doc["n_rollouts"], doc["wall_time"], doc["ball_velocity"][0]))
      stages = doc["stages"]
      print(rows[-1], flush=True)
  arm = pitchjax.load_model()
  in_process = ("pitchjax.optimize in this process, first call", "pitchjax.optimize in this process, second call")
  for label in () if args.console_only else in_process:
    t0 = time.perf_counter()
    config = solve.preset(args.preset, seed=args.seed, kernel=args.kernel, search_loop=args.search_loop)
    r = solve.optimize(arm, config)
    wall = time.perf_counter() - t0
    stages = r.stages
    rows.append((label, wall, r.n_rollouts, r.wall_time, float(r.evaluation.ball_velocity[0])))
    print(rows[-1], flush=True)
  by_stage = ", ".join(f"{s['method']} {s['rollouts']} rollouts in {s['wall_time']:.1f} s" for s in stages)

  results.write_table(
    args.out,
    [
      f"# The {args.preset} preset's optimize run (benchmarks/default_run.py)",
      "",
      results.header(),
      f"`pitchjax.solve.preset({args.preset!r})` "
      f"({(solve.DEFAULT if args.preset == 'default' else {}) or 'MATLAB defaults'}), seed {args.seed}, "
      f"kernel {args.kernel!r}, search loop {args.search_loop!r}. "
      "Wall: the whole process or call; "
      "in-run: `Result.wall_time` (from the optimizer's start to its end).",
      "",
      "| run | wall (s) | in-run (s) | rollouts | rollouts/s (in-run) | v_x (m/s) |",
      "| --- | --- | --- | --- | --- | --- |",
      *(f"| {label} | {wall:.1f} | {run:.1f} | {n} | {n / run:.0f} | {vx:.3f} |" for label, wall, n, run, vx in rows),
      "",
      f"The last run, by stage: {by_stage}.",
    ],
  )


if __name__ == "__main__":
  main()
