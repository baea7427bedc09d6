"""The pattern-search stage: MATLAB's ``patternsearch`` (``pitchjax.optim.pattern_search``) from each of a few starts.

After a swarm it polishes the ``Config.polish`` best swarms' ends, one per
basin (``run.distinct``), one unit each, the best first; MATLAB's hybrid
function polishes the best alone (``polish=1``).  As the first stage it starts
from the middle of the box, MATLAB's ``x0`` for an unconstrained start.  It
searches by the paper's cost, whatever the swarms searched: it polishes
feasible points.
"""

import numpy as np

from pitchjax import objective
from pitchjax.optim import pattern_search
from pitchjax.search.run import distinct, numbered

_REASONS = {
  pattern_search.MESH_TOLERANCE: "mesh size below MeshTolerance",
  pattern_search.MAX_ITERATIONS: "max iterations",
  pattern_search.MAX_EVALUATIONS: "max function evaluations",
}


def plan(config, dim, first):
  """The stage's line of the run's plan and the most rollouts it can take (``first``: the run's first stage)."""
  polish = 1 if first else config.polish
  return f"pattern search from {polish} point(s)", polish * pattern_search.default_limits(dim)[1] + int(first)


def batch(config, dim):
  """A poll: 2 ``dim`` points."""
  del config
  return 2 * dim


def run(run, key, starts):
  """Pattern search from the ``Config.polish`` best distinct ``starts`` (or the box's middle); the points it ends at."""
  del key  # deterministic
  problem = run.problem
  if starts is None:
    starts = yield from run.unit("start", lambda: start(run, 0.5 * (problem.lower + problem.upper)))
  else:
    starts = distinct(starts, run.config.polish, problem.duration)
  return (yield from polish(run, starts, "patternsearch"))


def polish(run, starts, stage):
  """Pattern search from each of ``starts`` (points), one unit each, named after ``stage``; their ends."""
  ends = []
  for name, (x, f) in zip(numbered(stage, len(starts)), starts, strict=True):
    ends += yield from run.unit(name, lambda x=x, f=f, name=name: _search(run, x, f, name))
  return sorted(ends, key=lambda xf: xf[1])


def start(run, x, tolerant=False):
  """The point ``x`` (or points, (K, D)) and its paper's cost, evaluated: a pattern search's starts (a list).

  ``tolerant``: ranked with a point feasible within the report tolerance as feasible (``objective.walled_cost``), as
  start points from files are: found in other arithmetic (another device, another batch), an optimum reads a little
  past its active limits here, and by the strict wall it would rank below every strictly feasible start."""
  x = np.atleast_2d(np.asarray(x, run.dtype))
  ev, walled = yield from run.evaluate(x)
  if tolerant:
    walled = objective.walled_cost(ev, run.config.cost, tolerant=True)
  return [(xi, float(f)) for xi, f in zip(x, walled, strict=True)]


def _search(run, x, f, name):
  c, problem = run.config, run.problem
  p = pattern_search.DEFAULTS._replace(initial_mesh_size=c.initial_mesh_size)
  mark = run.begin(name)
  max_iterations, max_evaluations = pattern_search.default_limits(problem.dim)
  state = pattern_search.init(x, f, problem.lower, problem.upper, p)
  while True:
    points = pattern_search.ask(state)
    _, walled = yield from run.evaluate(points)
    state = pattern_search.tell(state, points, walled, p, complete=c.complete_poll)
    run.record(name, int(state.iteration))
    flag = int(pattern_search.exit_flag(state, max_iterations, max_evaluations, p))
    if flag != pattern_search.RUNNING:
      break
  run.end(name, flag, _REASONS[flag], int(state.iteration), mark, float(state.f))
  return [(np.asarray(state.x), float(state.f))]
