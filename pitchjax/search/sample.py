"""The sample stage: the best ``Config.starts`` of ``Config.initial_sample`` random timing vectors, one per basin.

Each vector's two times per MTG uniform in ``[0, duration]`` and sorted
(``objective.Problem.sample``), ranked by the search's cost (``Config.penalty``:
its exact penalty, or the paper's wall), one batch: starts for a local stage
(``"sample+gradient"``, ``"sample+patternsearch"``).
"""

import jax
import numpy as np

from pitchjax.search.run import spread


def plan(config, dim, first):
  """The stage's line of the plan and its rollouts."""
  del dim, first
  return f"the best {config.starts} of {config.initial_sample} random timings", config.initial_sample


def batch(config, dim):
  """The stage's one batch: the sample."""
  del dim
  return config.initial_sample


def run(run, key, starts=None):
  """The sample's best ``Config.starts`` points, one per basin, the best first."""
  del starts
  c, problem = run.config, run.problem

  def draw():
    mark = run.begin("sample")
    x = problem.sample(jax.random.fold_in(key, 1), c.initial_sample)
    ev, walled = yield from run.evaluate(x)
    run.record("initial sample", 0)
    run.end("sample", 0, f"a sample of {c.initial_sample}", 1, mark, float(np.min(walled)))
    ranked = np.argsort(np.asarray(ev.cost), kind="stable")  # by the search's cost; each point keeps the paper's
    picked = ranked[spread(x[ranked], c.starts, problem.duration)]
    return [(x[i], float(walled[i])) for i in picked]

  return (yield from run.unit("sample", draw))
