"""Where the test suite's time goes: per test, the XLA programs it compiles and the seconds it traces, lowers and
compiles them (JAX's monitoring events), as a pytest plugin, and the table of a run's counts.

    PYTHONPATH=benchmarks COMPILE_COUNTS=counts.json python -m pytest -q -p compile_counts -m "not float64"
    python benchmarks/compile_counts.py counts.json [--top 30] [--out benchmarks/results/test_compiles.md]

Only the pytest process is counted: a test's subprocesses (the CLI's, the
sweep's, the notebooks' kernels) compile in their own, and show in
``--durations`` alone.
"""

import argparse
import collections
import json
import os

import jax

_EVENTS = {
  "/jax/core/compile/jaxpr_trace_duration": "trace",
  "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
  "/jax/core/compile/backend_compile_duration": "compile",
}
_FUNCTION = "function "  # a count's key prefix: the compile seconds of one function's programs
_counts = collections.defaultdict(collections.Counter)
_current = ["<collection>"]


def _listener(event, duration, fun_name=None, **kwargs):
  name = _EVENTS.get(event)
  if name:
    _counts[_current[0]][name] += duration
    if name == "compile":
      _counts[_current[0]]["programs"] += 1
      _counts[_current[0]][f"{_FUNCTION}{fun_name}"] += duration


def pytest_configure(config):
  jax.monitoring.register_event_duration_secs_listener(_listener)


def pytest_runtest_setup(item):
  _current[0] = item.nodeid


def pytest_sessionfinish(session):
  with open(os.environ.get("COMPILE_COUNTS", "compile_counts.json"), "w") as f:
    json.dump(_counts, f)


def _functions(counts):
  return sorted(((k, v) for k, v in counts.items() if k.startswith(_FUNCTION)), key=lambda kv: -kv[1])


def main():
  from pitchjax import results

  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("counts", help="the JSON the plugin wrote")
  parser.add_argument("--top", type=int, default=30)
  parser.add_argument("--out", default="benchmarks/results/test_compiles.md")
  args = parser.parse_args()
  with open(args.counts) as f:
    counts = {test: collections.Counter(c) for test, c in json.load(f).items()}
  total = collections.Counter()
  for c in counts.values():
    total.update(c)
  by_file = collections.defaultdict(collections.Counter)
  for test, c in counts.items():
    by_file[test.split("::")[0]].update(c)

  def row(name, c):
    return (
      f"| {name} | {int(c['programs'])} | {c['trace']:.1f} | {c['lower']:.1f} | {c['compile']:.1f} | "
      f"{c['trace'] + c['lower'] + c['compile']:.1f} |"
    )

  head = ["| {} | programs | trace (s) | lower (s) | compile (s) | all (s) |", "| --- | --- | --- | --- | --- | --- |"]
  tests = sorted(counts.items(), key=lambda kv: -(kv[1]["trace"] + kv[1]["lower"] + kv[1]["compile"]))
  results.write_table(
    args.out,
    [
      "# The test suite's compiles (benchmarks/compile_counts.py)",
      "",
      results.header(),
      f"The pytest process only (a test's subprocesses compile in their own). All tests: {int(total['programs'])} "
      f"programs compiled, {total['trace']:.0f} s tracing, {total['lower']:.0f} s lowering, "
      f"{total['compile']:.0f} s in XLA's compiler.",
      "",
      "## By file",
      "",
      head[0].format("file"),
      head[1],
      *(row(name, c) for name, c in sorted(by_file.items(), key=lambda kv: -kv[1]["compile"])),
      "",
      f"## The {args.top} tests that spend most",
      "",
      head[0].format("test"),
      head[1],
      *(row(name, c) for name, c in tests[: args.top]),
      "",
      "## What the 5 costliest compile most (compile seconds by function, the top 6)",
      "",
      *(
        f"- {name}: " + ", ".join(f"{k.removeprefix(_FUNCTION)} {v:.1f} s" for k, v in _functions(c)[:6])
        for name, c in tests[:5]
      ),
    ],
  )


if __name__ == "__main__":
  main()
