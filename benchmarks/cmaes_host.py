"""How much of the CMA-ES preset's run is pycma's own arithmetic on the host.

The CMA-ES stage (``pitchjax.search.cmaes``) runs pycma's ``ask`` and ``tell`` in
Python for every run in flight, one after another, then evaluates every run's
population in one batch. On a GPU the batch is cheap and the host's part is not
(``docs/speed.md``). This runs ``pitchjax.optimize`` with ``--preset cmaes`` twice
in one process (the first call compiles) and times, in the second, the calls
into pycma's ``CMAEvolutionStrategy`` (``ask``, ``tell``, ``stop``) against the
CMA-ES stage's wall time.

    python benchmarks/cmaes_host.py [--seed 0] [--kernel xla] [--out benchmarks/results/cmaes_host.md]
"""

import argparse
import functools
import time

import cma

import pitchjax
from pitchjax import objective, results, solve

_TIMED = ("ask", "tell", "stop")


def _timed(spent, name, method):
  """``method`` with its wall time added to ``spent[name]``."""

  @functools.wraps(method)
  def timed(*args, **kwargs):
    t0 = time.perf_counter()
    try:
      return method(*args, **kwargs)
    finally:
      spent[name] += time.perf_counter() - t0

  return timed


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--kernel", choices=objective.KERNELS, default="xla", help="how the search's batches roll out")
  parser.add_argument("--out", default="benchmarks/results/cmaes_host.md")
  args = parser.parse_args()
  spent = dict.fromkeys(_TIMED, 0.0)
  for name in _TIMED:
    setattr(cma.CMAEvolutionStrategy, name, _timed(spent, name, getattr(cma.CMAEvolutionStrategy, name)))
  arm = pitchjax.load_model()
  config = solve.preset("cmaes", seed=args.seed, kernel=args.kernel)
  solve.optimize(arm, config)  # compiles
  spent.update(dict.fromkeys(_TIMED, 0.0))
  r = solve.optimize(arm, config)
  runs = [s for s in r.stages if s["method"].startswith("cmaes")]
  stage = max(s["wall_time"] for s in runs)  # side by side: each run's clock starts with the stage
  generations = max(s["iterations"] for s in runs)
  host = sum(spent.values())
  results.write_table(
    args.out,
    [
      "# pycma's share of the CMA-ES preset's run (benchmarks/cmaes_host.py)",
      "",
      results.header(),
      f"`pitchjax.optimize` with `solve.preset('cmaes')`, seed {args.seed}, kernel {args.kernel!r}, its second call in "
      f"this process (compiled): {config.restarts} runs of population {runs[0]['rollouts'] // runs[0]['iterations']}, "
      f"{r.n_rollouts} rollouts, v_x {float(r.evaluation.ball_velocity[0]):.3f} m/s, {r.wall_time:.1f} s in the run.",
      "",
      "| | s | share of the stage |",
      "| --- | --- | --- |",
      f"| the CMA-ES stage ({len(runs)} runs side by side, {generations} generations) | {stage:.1f} | 1.00 |",
      *(f"| pycma `CMAEvolutionStrategy.{name}` | {spent[name]:.1f} | {spent[name] / stage:.2f} |" for name in _TIMED),
      f"| pycma in all | {host:.1f} | {host / stage:.2f} |",
      f"| the rest (the batches' rollouts, the stage's own code) | {stage - host:.1f} | {(stage - host) / stage:.2f} |",
      "",
      f"A generation: {stage / generations * 1e3:.0f} ms, of it pycma {host / generations * 1e3:.0f} ms.",
    ],
  )


if __name__ == "__main__":
  main()
