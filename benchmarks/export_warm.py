"""A warm process's first call of the search's program: traced, or read back from ``jax.export``.

Issue 35's warm run spends its time tracing (docs/speed.md: 10.7 s of an H200's
warm default run) although the persistent compilation cache holds every
compiled program. This measures, on one program (``Problem.eval``'s, the
default problem, a batch of ``--batch``), what serializing it once with
``jax.export`` saves: each round starts two fresh processes sharing one
compilation cache, one that traces the program and one that deserializes it,
and times the first call of each (until its results are ready) and the same
results. A prototype of the change, not the change: ``pitchjax`` still traces.
Needs ``flatbuffers`` (the ``bench`` extra) for ``jax.export``'s serialization.

    python benchmarks/export_warm.py [--batch 100] [--rounds 3] [--out benchmarks/results/export_warm.md]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

_MODES = ("trace", "export")


def _child(mode, artifact, batch):
  """One fresh process's first call of the program (``mode``): prints its times and a digest of its results."""
  t0 = time.perf_counter()
  import jax
  import numpy as np

  import pitchjax
  from pitchjax import objective, timings

  imports = time.perf_counter() - t0
  problem = objective.Problem(pitchjax.load_model())
  *inputs, _ = problem._inputs(timings.random_valid(0, batch), None)
  jax.export.register_namedtuple_serialization(objective.Evaluation, serialized_name="pitchjax.Evaluation")
  t0 = time.perf_counter()
  if mode == "save":
    exported = jax.export.export(problem._eval)(*inputs)
    with open(artifact, "wb") as f:
      f.write(exported.serialize())
    jax.block_until_ready(problem._eval(*inputs))  # the traced program's own cache entry (another module's)
    run = exported.call
  elif mode == "export":
    with open(artifact, "rb") as f:
      run = jax.export.deserialize(bytearray(f.read())).call
  else:
    run = problem._eval
  out = jax.block_until_ready(run(*inputs))
  first = time.perf_counter() - t0
  digest = [float(np.nansum(np.asarray(leaf, float))) for leaf in jax.tree.leaves(out)]
  print(json.dumps({"imports": imports, "first": first, "digest": digest}))


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--batch", type=int, default=100)
  parser.add_argument("--rounds", type=int, default=3)
  parser.add_argument("--out", default="benchmarks/results/export_warm.md")
  parser.add_argument("--child", choices=("save", *_MODES), help=argparse.SUPPRESS)
  parser.add_argument("--artifact", help=argparse.SUPPRESS)
  args = parser.parse_args()
  if args.child:
    return _child(args.child, args.artifact, args.batch)

  from pitchjax import results  # after the children's imports are timed, not before: this process's own

  with tempfile.TemporaryDirectory() as tmp:
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": os.path.join(tmp, "cache")}
    artifact = os.path.join(tmp, "eval.jax")

    def child(mode):
      cmd = [sys.executable, __file__, "--child", mode, "--artifact", artifact, "--batch", str(args.batch)]
      return json.loads(subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout)

    saved = child("save")  # compiles into the cache, writes the artifact
    runs = {mode: [] for mode in _MODES}
    for _ in range(args.rounds):
      for mode in _MODES:
        runs[mode].append(child(mode))
  same = all(r["digest"] == runs["trace"][0]["digest"] for rs in runs.values() for r in rs)
  best = {mode: min(r["first"] for r in rs) for mode, rs in runs.items()}
  results.write_table(
    args.out,
    [
      "# A warm process's first call of the search's program, traced or read back (benchmarks/export_warm.py)",
      "",
      results.header(),
      f"`Problem.eval`'s program, the default problem, a batch of {args.batch}; each process fresh, the "
      f"compilation cache warm (filled by a first process that compiled both, {saved['first']:.1f} s, and wrote "
      f"the `jax.export` artifact); {args.rounds} rounds, the two kinds alternated.",
      "",
      "| first call | runs (s) | best (s) | imports (s, median) |",
      "| --- | --- | --- | --- |",
      *(
        f"| {label} | {', '.join(format(r['first'], '.2f') for r in runs[mode])} | {best[mode]:.2f} | "
        f"{sorted(r['imports'] for r in runs[mode])[args.rounds // 2]:.2f} |"
        for mode, label in zip(_MODES, ("traced", "deserialized (`jax.export`)"), strict=True)
      ),
      "",
      f"Deserialized: {best['export'] / best['trace']:.2f}x the traced first call (best of each); the results "
      f"{'the same' if same else 'NOT the same'} (each leaf's sum).",
    ],
  )


if __name__ == "__main__":
  main()
