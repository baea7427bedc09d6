"""The CMA-ES stage: ``Config.restarts`` small CMA-ES runs (pycma's ``CMAEvolutionStrategy``) side by side, each a unit.

Run r is Hansen's CMA-ES (the ``cma`` package, a dependency) of pycma's default
population, 4 + floor(3 ln D) (``Config.swarm_size`` if given), from a point of
the unit box drawn from its own key (after another stage, from the r-th point it
hands on: ``"sample+cmaes"``), with a first step of ``CMAES_SIGMA`` of the box:
the local regime of BIPOP-CMA-ES (Hansen 2009) alone, many cheap local searches
from many places (docs/optimizers.md measures why: one large population settles
in one basin, the lesser one). Each generation is one batch of every run in
flight, ``Config.parallel_swarms`` of them side by side (by default all of them:
populations of ten fill a batch only together); when a run stops, its slot takes
the next. Run r draws from its own generator, so its path does not depend on
what runs beside it.

A run searches the search's cost (``Config.penalty``'s exact penalty, or the
paper's wall); the timings a point stands for are its pairs read sorted, so
that every point of the box is a valid timing vector (a derivative-free search
does not mind the sort's kink); an MTG of ``Config.held_off`` is off in every
point, its pair at (0, 0), whatever the run's two coordinates for it, and so is
an MTG whose window is shorter than ``Config.off_window`` of the duration.  It stops
on pycma's own tests, its best value moving less than
``Config.function_tolerance`` (relative) over
``Config.max_stall_iterations`` generations, or ``max_iterations``.  Its end
is the best point it evaluated by the paper's cost.
"""

import jax
import numpy as np

from pitchjax.search import swarm
from pitchjax.search.run import numbered

CMAES_SIGMA = 0.1  # the first step, a fraction of each timing's range: a local search (docs/optimizers.md)


def population(config, dim):
  """``Config.swarm_size``, or pycma's default population for ``dim`` variables."""
  return config.swarm_size or 4 + int(3 * np.log(dim))


def parallel_runs(config):
  """``Config.parallel_swarms``, or all the restarts."""
  return min(config.restarts, config.parallel_swarms or config.restarts)


def batch(config, dim):
  """A generation of the runs side by side."""
  return population(config, dim) * parallel_runs(config)


def plan(config, dim, first):
  """The stage's line of the run's plan and the most rollouts it can take."""
  del first
  size = population(config, dim)
  label = f"{config.restarts} CMA-ES run(s) of population {size}, {parallel_runs(config)} side by side"
  return label, config.restarts * size * swarm.max_iterations(config, dim)


def run(run, key, starts=None):
  """The runs' ends (one point each), the best first; run r starts from ``starts[r]`` (the stage before's ends:
  ``"sample+cmaes"``) where there is one, else from a random point of the box."""
  try:
    import cma
  except ImportError:
    raise ValueError("the CMA-ES stage needs the cma package (a dependency of pitchjax): pip install cma") from None
  c = run.config
  held = held_off(run.problem.model.definition, c.held_off)
  units = numbered("cmaes", c.restarts)
  queue = [r for r in range(c.restarts) if units[r] not in run.finished]

  def start(r):
    x0 = None if starts is None or r >= len(starts) else _unit(run.problem, starts[r][0])
    return _Strategy(run, cma, key, r, units[r], x0)

  slots = [start(r) for r in queue[: parallel_runs(c)]]
  queue = queue[len(slots) :]
  generation = 0
  while slots:
    asked = [np.asarray(s.es.ask()) for s in slots]
    # pycma's bound transform keeps the points in the box, up to round-off
    x = _timings(run.problem, np.clip(np.concatenate(asked), 0.0, 1.0), held, c.off_window)
    ev, walled = yield from run.evaluate(x)
    rows = np.cumsum([len(a) for a in asked])[:-1]
    search = np.asarray(ev.cost, float)
    for s, a, *part in zip(slots, asked, *(np.split(v, rows) for v in (x, search, walled)), strict=True):
      s.tell(a, *part)
    generation += 1
    running = []
    for s in slots:
      if s.running(c):
        running.append(s)
        continue
      s.finish(run)
      if queue:
        running.append(start(queue.pop(0)))
    slots = running
    done = sum(n in run.finished for n in units)
    run.record("cmaes", generation, f"cmaes, {done}/{c.restarts} runs done" if c.restarts > 1 else None)
  return sorted((run.finished[n][0] for n in units), key=lambda xf: xf[1])


class _Strategy:
  """Run r in flight: pycma's strategy, its unit, its best point by the paper's cost, its generations' best values
  by the search's cost."""

  def __init__(self, run, cma, key, r, name, x0=None):
    c, dim = run.config, run.problem.dim
    seed = int(jax.random.randint(jax.random.fold_in(key, 3 + r), (), 1, 2**31 - 1))
    rng = np.random.default_rng(seed)
    uniform = rng.uniform(0.0, 1.0, dim)  # drawn either way: a run's draws do not depend on its start
    x0 = uniform if x0 is None else x0
    options = {
      "bounds": [0.0, 1.0],
      "popsize": population(c, dim),
      "randn": lambda *shape: rng.standard_normal(shape),  # its own draws, not NumPy's global generator
      "seed": np.nan,  # pycma then leaves NumPy's global generator alone
      "verbose": -9,
      "maxiter": swarm.max_iterations(c, dim),
      "tolfun": 0.0,
      "tolfunhist": 0.0,
      "tolflatfitness": c.max_stall_iterations,
    }
    self.es = cma.CMAEvolutionStrategy(x0, CMAES_SIGMA, options)
    self.name, self.mark = name, run.begin(name)
    self.end, self.history, self.stalled = (None, np.inf), [], False

  def tell(self, asked, x, search, walled):
    """The generation's points ``asked`` (the timings ``x``), their costs by the search's and the paper's."""
    self.es.tell(list(asked), np.where(np.isfinite(search), search, 1e30).tolist())
    i = int(np.argmin(walled))
    if walled[i] < self.end[1]:
      self.end = (x[i], float(walled[i]))
    self.history.append(float(search.min()))

  def running(self, config):
    """Whether the run goes on: neither the stall test nor pycma's tests stop it."""
    self.stalled = _stalled(self.history, config.max_stall_iterations, config.function_tolerance)
    return not (self.stalled or self.es.stop())

  def finish(self, run):
    """Ends the run's unit: MATLAB's exit flag 1 for a stall, 0 else."""
    reason = "stall: relative change below FunctionTolerance" if self.stalled else f"pycma: {', '.join(self.es.stop())}"
    rollouts = self.es.popsize * len(self.history)  # its own: the batches held the runs beside it too
    run.end(self.name, int(self.stalled), reason, len(self.history), self.mark, self.end[1], rollouts)
    run.finish(self.name, [self.end])


def _stalled(history, window, tolerance):
  """MATLAB's stall test on the generations' best values: a relative change of at most ``tolerance`` over
  ``window`` generations."""
  if len(history) <= window:
    return False
  best = np.minimum.accumulate(history)
  return abs(best[-1 - window] - best[-1]) <= tolerance * max(1.0, abs(best[-1]))


def _unit(problem, x):
  """The unit-box point that the timing vector ``x`` (t_on <= t_off) is: ``_timings``' inverse."""
  return np.clip((np.asarray(x, float) - problem.lower) / (problem.upper - problem.lower), 0.0, 1.0)


def held_off(definition, names):
  """The indices of the MTGs named ``names`` (``Config.held_off``) in the model's ``definition``."""
  unknown = [n for n in names if n not in definition.mtgs]
  if unknown:
    raise ValueError(
      f"held_off: no MTG {', '.join(map(repr, unknown))} in the {definition.name} model ({', '.join(definition.mtgs)})"
    )
  return [definition.mtgs.index(n) for n in names]


def _timings(problem, u, held, window):
  """The timing vectors (B, D) that unit-box points (B, D) stand for: each pair read sorted, the MTGs ``held``
  (indices) and those whose window is shorter than ``window`` of the box off, their pairs at (0, 0)."""
  n = problem.dim // 2
  on, off = np.minimum(u[:, :n], u[:, n:]), np.maximum(u[:, :n], u[:, n:])
  dead = off - on < window
  dead[:, held] = True
  on[dead] = off[dead] = 0.0
  return problem.lower + (problem.upper - problem.lower) * np.concatenate([on, off], axis=1)
