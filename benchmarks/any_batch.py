"""A run's time with the search's program traced once for every batch size, or once a size as ``jit`` does.

A search's batches pass through several of ``devices.padded_size``'s sizes (a
run of ``--preset cmaes`` up to 20 in its CMA-ES stage alone), and ``jax.jit``
traces its program again for each. A prototype, not pitchjax's code: the
``any_batch`` way wraps every program ``objective._evaluator`` makes in
``any_batch`` below, which exports it (``jax.export``) at its first call with a
symbolic batch, a multiple of the device count, and then compiles (or reads
from the compilation cache) that one program for each size; the ``traced``
way is pitchjax as it is. This times the console script's run of each command
given, in fresh processes, both ways, each way with its own compilation cache,
filled by a first run (cold) and read by a second (warm), the ways taking
turns so that other work on the machine weighs on both alike. The runs must
print the same search (rollouts and v_x are compared).

    python benchmarks/any_batch.py [--runs "--seed 0" "--preset cmaes --seed 0"] [--out benchmarks/results/any_batch.md]
"""

import argparse
import functools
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


def any_batch(f):
  """``f``, a jitted function of ``devices.shard``'s batches, traced once for every batch size (one export per shape
  of a row and dtypes)."""
  from pitchjax import devices

  programs = {}

  def call(*args):
    key = tuple((a.shape[1:], a.dtype) for a in args)
    if key not in programs:
      n, sharding = devices._sharding()
      (k,) = jax.export.symbolic_shape("k")
      specs = [jax.ShapeDtypeStruct((n * k, *a.shape[1:]), a.dtype, sharding=sharding) for a in args]
      programs[key] = jax.jit(jax.export.export(f)(*specs).call)
    return programs[key](*args)

  return call


def _child(way, argv):
  """The console script with ``argv``, the search's programs wrapped in ``any_batch`` for that way."""
  from pitchjax import cli, objective

  if way == "any_batch":
    evaluator = objective._evaluator
    objective._evaluator = functools.cache(lambda *a, **k: any_batch(evaluator(*a, **k)))
  sys.argv = ["pitchjax", *argv]
  cli.run()


def _run(way, args, cache):
  t0 = time.perf_counter()
  out = subprocess.run(
    [sys.executable, __file__, "--child", way, "optimize", *args.split()],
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
  if sys.argv[1:2] == ["--child"]:
    return _child(sys.argv[2], sys.argv[3:])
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
    "filled by the cold run (warm); `traced`: pitchjax as it is (`jit` traces each batch size), `any_batch`: the "
    "search's programs exported once with a symbolic batch (this script's prototype).",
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
