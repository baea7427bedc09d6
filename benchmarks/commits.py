"""The search's program timed at two commits, in processes alternated: what a change did to this machine's speed.

Each commit is checked out into a temporary worktree, and a fresh process per
commit and round (``pitchjax`` imported from that worktree, no compilation
cache) times ``objective.Problem.eval`` of the default problem at each batch
(compile apart, then the best of 5 calls) and one whole PSO generation of a
swarm of ``--swarm`` (``throughput._generation_time``, the commit's own).  The
commits alternate, round after round, so that the machine's drift hits both
alike; each cell is the best of the rounds.

    python benchmarks/commits.py BEFORE [AFTER] [--batches 8,64,512] [--swarm 100] [--rounds 2]
        [--out benchmarks/results/commits.md]

AFTER defaults to the working tree's HEAD.
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

import numpy as np

from pitchjax import results

_ROOT = pathlib.Path(__file__).resolve().parents[1]

# Run in a worktree: prints the timings as one JSON line.
_TIMER = """
import json, sys, time
import jax
sys.path.insert(0, "benchmarks")
import pitchjax, throughput
from pitchjax import objective, results, timings
assert pitchjax.__file__.startswith(sys.argv[1]), pitchjax.__file__
problem = objective.Problem(pitchjax.load_model())
out = {}
for b in map(int, sys.argv[2].split(",")):
  x = timings.random_valid(b, b)
  t0 = time.perf_counter()
  jax.block_until_ready(problem.eval(x))
  compile_s = time.perf_counter() - t0
  x = timings.random_valid(b + 1, b)
  out[b] = (compile_s, results.best_of(lambda: jax.block_until_ready(problem.eval(x)), 5))
out["generation"] = throughput._generation_time(problem, int(sys.argv[3]))
print(json.dumps(out))
"""


def _revision(rev: str) -> str:
  return subprocess.run(
    ["git", "rev-parse", "--short", rev], cwd=_ROOT, check=True, capture_output=True, text=True
  ).stdout.strip()


def _time(tree: pathlib.Path, batches: str, swarm: int) -> dict:
  env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"} | {"PYTHONPATH": str(tree)}
  done = subprocess.run(
    [sys.executable, "-c", _TIMER, str(tree), batches, str(swarm)],
    cwd=tree,
    env=env,
    check=True,
    capture_output=True,
    text=True,
  )
  return json.loads(done.stdout.strip().splitlines()[-1])


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("before")
  parser.add_argument("after", nargs="?", default="HEAD")
  parser.add_argument("--batches", default="8,64,512")
  parser.add_argument("--swarm", type=int, default=100)
  parser.add_argument("--rounds", type=int, default=2)
  parser.add_argument("--out", default="benchmarks/results/commits.md")
  args = parser.parse_args()
  revs = [_revision(args.before), _revision(args.after)]
  with tempfile.TemporaryDirectory() as tmp:
    trees = [pathlib.Path(tmp) / rev for rev in revs]
    for rev, tree in zip(revs, trees, strict=True):
      subprocess.run(["git", "worktree", "add", "--detach", "-q", str(tree), rev], cwd=_ROOT, check=True)
    try:
      rounds = []
      for r in range(args.rounds):
        rounds.append([_time(tree, args.batches, args.swarm) for tree in trees])
        print(f"round {r + 1}: {rounds[-1]}", flush=True)
    finally:
      for tree in trees:
        subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=_ROOT, check=True)
  # Per commit, each number's best over the rounds (compile and run apart).
  best = [{k: np.min([rd[i][k] for rd in rounds], axis=0) for k in rounds[0][i]} for i in range(2)]
  lines = [
    f"# {revs[0]} against {revs[1]} (benchmarks/commits.py)",
    "",
    results.header(),
    f"`Problem.eval` of the default problem (chain); a fresh process per commit and round, {args.rounds} rounds "
    "alternated, no compilation cache; each cell the best of the rounds (a call: the best of 5).",
    "",
    f"| batch | compile {revs[0]} (s) | compile {revs[1]} (s) | run {revs[0]} (ms) | run {revs[1]} (ms) | "
    f"{revs[1]} / {revs[0]} |",
    "| --- | --- | --- | --- | --- | --- |",
  ]
  for b in args.batches.split(","):
    (c0, r0), (c1, r1) = best[0][b], best[1][b]
    lines.append(f"| {b} | {c0:.1f} | {c1:.1f} | {r0 * 1e3:.2f} | {r1 * 1e3:.2f} | {r1 / r0:.3f} |")
  g0, g1 = best[0]["generation"], best[1]["generation"]
  lines += [
    "",
    f"One PSO generation of a swarm of {args.swarm}: {g0 * 1e3:.2f} ms at {revs[0]}, {g1 * 1e3:.2f} ms at "
    f"{revs[1]}: {g1 / g0:.3f}.",
  ]
  results.write_table(args.out, lines)


if __name__ == "__main__":
  main()
