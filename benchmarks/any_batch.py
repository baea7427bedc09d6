"""A run's time with each program traced once for every batch size (``devices.any_batch``) or once a size (``jit``).

A search's batches pass through many of ``devices.padded_size``'s sizes, and
``jax.jit`` traces its program again for each; ``Problem.eval`` and
``Problem.linearize`` now export theirs once with a symbolic batch
(``devices.any_batch``). This times the console script's run of each command
given, in fresh processes, both ways: ``traced`` replaces ``any_batch`` by the
function itself (``jit``'s behaviour before the change). Each way has its own
compilation cache, filled by a first run (cold) and read by a second (warm),
the ways taking turns so that other work on the machine weighs on both alike.
The runs print the same search (its rollouts and v_x are compared).

    python benchmarks/any_batch.py [--runs "--seed 0" "--preset cmaes --seed 0"] [--out benchmarks/results/any_batch.md]
"""

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time

import jax

_WAYS = ("traced", "any_batch")
# The console script, with any_batch replaced by the function itself for the "traced" way.
_CHILD = """
import sys
from pitchjax import cli, devices
if sys.argv[1] == "traced":
  devices.any_batch = lambda f: f
sys.argv = ["pitchjax", *sys.argv[2:]]
cli.run()
"""


def _run(way, args, cache):
  t0 = time.perf_counter()
  out = subprocess.run(
    [sys.executable, "-c", _CHILD, way, "optimize", *args.split()],
    env={**os.environ, "XDG_CACHE_HOME": cache},
    capture_output=True,
    text=True,
    check=True,
  ).stdout
  wall = time.perf_counter() - t0
  rollouts = re.search(r"^(\d+) rollouts and", out, re.M).group(1)
  vx = re.search(r"^  m/s\s+(\S+)", out, re.M).group(1)
  return {"wall": wall, "rollouts": int(rollouts), "vx": float(vx)}


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--runs", nargs="+", default=["--seed 0", "--preset cmaes --seed 0"])
  parser.add_argument("--out", default=None, help="a Markdown file for the table")
  args = parser.parse_args()
  rows = []
  for command in args.runs:
    with tempfile.TemporaryDirectory() as root:
      caches = {w: os.path.join(root, w) for w in _WAYS}
      times = {w: [] for w in _WAYS}
      for _ in ("cold", "warm"):
        for w in _WAYS:
          times[w].append(_run(w, command, caches[w]))
          print(json.dumps({"command": command, "way": w, **times[w][-1]}), flush=True)
    same = len({(t["rollouts"], t["vx"]) for ts in times.values() for t in ts}) == 1
    rows.append((command, times, same))
  lines = [
    f"# One trace for every batch size: `python benchmarks/any_batch.py` ({platform.node() or 'this machine'}, "
    f"{os.cpu_count()} CPUs, jax {jax.__version__}, {time.strftime('%Y-%m-%d')})",
    "",
    "Wall time of `pitchjax optimize ARGS` in a fresh process, with its own compilation cache empty (cold) and then "
    "filled by the cold run (warm); `traced`: every program traced for each batch size (`jit`), `any_batch`: "
    "`Problem.eval`'s and `Problem.linearize`'s exported once (`devices.any_batch`).",
    "",
    "| ARGS | traced cold (s) | any_batch cold (s) | traced warm (s) | any_batch warm (s) | warm ratio | same search |",
    "| --- | --- | --- | --- | --- | --- | --- |",
  ]
  for command, t, same in rows:
    ratio = t["any_batch"][1]["wall"] / t["traced"][1]["wall"]
    walls = " | ".join(f"{t[w][i]['wall']:.1f}" for i in (0, 1) for w in _WAYS)
    lines.append(f"| `{command}` | {walls} | {ratio:.2f} | {'yes' if same else 'NO'} |")
  text = "\n".join(lines) + "\n"
  print(text)
  if args.out:
    with open(args.out, "w") as f:
      f.write(text)


if __name__ == "__main__":
  main()
