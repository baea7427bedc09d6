"""Wall time of the default ``pitchjax optimize`` run: fresh process, warm compilation cache, compiled.

Three measurements of the same run (the ``--preset``, the default's unless
told, and ``--seed``):
* the console script in a fresh process with an empty compilation cache (what
  a first-time user waits);
* the console script again, in a fresh process, with the cache the first run
  filled (every later run from the command line);
* ``pitchjax.optimize`` called twice in this process: the first call compiles,
  the second runs compiled programs only (a notebook's second run).

``--compiles`` logs every compile of the console runs (``JAX_LOG_COMPILES``) and
tabulates them: how many programs, their compile and tracing times, the costliest.

    python benchmarks/default_run.py [--preset default] [--seed 0] [--kernel xla] [--search-loop host]
        [--console-only] [--compiles] [--out benchmarks/results/default_run.md]
"""

import argparse
import collections
import json
import os
import re
import subprocess
import sys
import tempfile
import time

import pitchjax
from pitchjax import objective, results, solve


def _console(preset, seed, kernel, loop, cache, out, compiles):
  """Runs ``pitchjax optimize`` in a fresh process; its wall time (s), result document and, if ``compiles``, its
  log of compiles (else None)."""
  env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
  env["XDG_CACHE_HOME"] = cache
  if compiles:
    env["JAX_LOG_COMPILES"] = "1"
  t0 = time.perf_counter()
  cmd = ["optimize", "--preset", preset, "--seed", str(seed), "--kernel", kernel, "--search-loop", loop, "--out", out]
  # -P: the package on the environment's path (PYTHONPATH, the install), not one in the working folder, so that a
  # PYTHONPATH of another version of the package measures that version (on 2026-12-25 a GPU call's "before" runs
  # imported the working tree's package from the folder the command ran in).
  done = subprocess.run(
    [sys.executable, "-P", "-c", "from pitchjax import cli; cli.run()", *cmd],
    env=env,
    check=True,
    stdout=subprocess.DEVNULL,
    stderr=subprocess.PIPE if compiles else None,
    text=True,
  )
  wall = time.perf_counter() - t0
  with open(os.path.join(out, "result.json")) as f:
    return wall, json.load(f), done.stderr


def compile_row(log: str, label: str, shown: float = 1.0) -> str:
  """A table row of a ``JAX_LOG_COMPILES`` log: the programs compiled, their compile and tracing times, and each
  program whose compiles took more than ``shown`` s in all."""
  compiled = [(n, float(t)) for n, t in re.findall(r"Finished XLA compilation of (\S+) in ([0-9.]+) sec", log)]
  traced = sum(float(t) for t in re.findall(r"Finished tracing \S+ for jit in ([0-9.]+) sec", log))
  by_name = collections.defaultdict(lambda: [0, 0.0])
  for name, t in compiled:
    by_name[name][0] += 1
    by_name[name][1] += t
  big = sorted(((t, n, name) for name, (n, t) in by_name.items() if t > shown), reverse=True)
  rest = [(n, t) for name, (n, t) in by_name.items() if t <= shown]
  costliest = ", ".join(f"`{name}` {t:.1f} s" + (f" ({n} programs)" if n > 1 else "") for t, n, name in big)
  return (
    f"| {label} | {len(compiled)} | {sum(t for _, t in compiled):.1f} | {traced:.1f} | {costliest} | "
    f"{sum(n for n, _ in rest)} programs, {sum(t for _, t in rest):.1f} s |"
  )


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--preset", choices=solve.PRESETS, default="default")
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--out", default="benchmarks/results/default_run.md")
  parser.add_argument("--kernel", choices=objective.KERNELS, default="xla", help="how the search's batches roll out")
  parser.add_argument("--search-loop", choices=solve.SEARCH_LOOPS, default="host", help="where the swarms' loop runs")
  parser.add_argument("--console-only", action="store_true", help="only the two console-script runs")
  parser.add_argument("--compiles", action="store_true", help="log and tabulate the console runs' compiles")
  args = parser.parse_args()
  rows, compiles = [], []
  with tempfile.TemporaryDirectory() as tmp:
    cache = os.path.join(tmp, "cache")
    for label in ("console script, fresh process, empty cache", "console script, fresh process, warm cache"):
      run = os.path.join(tmp, label[-10:].replace(" ", "_"))
      wall, doc, log = _console(args.preset, args.seed, args.kernel, args.search_loop, cache, run, args.compiles)
      rows.append((label, wall, doc["n_rollouts"], doc["wall_time"], doc["ball_velocity"][0]))
      if log is not None:
        compiles.append(compile_row(log, label))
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
      *(
        [
          "",
          "Compiles (`JAX_LOG_COMPILES`; with the cache warm, a compile is the cache's load):",
          "",
          "| run | programs | compile (s) | tracing (s) | costliest | the rest |",
          "| --- | --- | --- | --- | --- | --- |",
          *compiles,
        ]
        if compiles
        else []
      ),
    ],
  )


if __name__ == "__main__":
  main()
