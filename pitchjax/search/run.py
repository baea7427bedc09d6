"""A run's ledger: what every stage shares (the best point, the counts, the budget, the history, checkpoints).

A stage never evaluates anything itself: it asks the run (``Run.evaluate``,
``Run.linearize``), and the run yields a request (``Evaluate``,
``Linearize``) to whatever drives it, ``pitchjax.solve.optimize`` or
``solve.SideBySide``, which answers each request with the problem's program
and sends the answer back.  So a driver can answer the requests of several
runs as one batch, and the run sees every point evaluated: it keeps the best
by the paper's cost (``objective.walled_cost``), counts it against the
budget and records it in the history.

A run is a sequence of units of work (a swarm, a polish, a gradient
descent), each deterministic given the seed: ``unit`` runs one and records the
points it ended at, and ``save`` hands the run's state, a JSON-able dict, to
the checkpoint callback; a run made with that state (``resume``) reads the
finished units' points back instead of running them again.
"""

import dataclasses
import time
from typing import NamedTuple

import numpy as np

from pitchjax import objective


class Evaluate(NamedTuple):
  """A request: the ``objective.Evaluation`` of the points ``x`` (B, D), by the search's cost."""

  x: np.ndarray


class Linearize(NamedTuple):
  """A request: the ``objective.Linearization`` of the points ``x`` (B, D) with the activation's edge ``width`` (s)."""

  x: np.ndarray
  width: float


class OutOfBudget(Exception):
  """The next request would take the run past ``Config.budget``; its argument, the rollouts it would take the run
  to."""


# A point and its value by the paper's cost: what a unit ends at.
Point = tuple[np.ndarray, float]


class Run:
  """The bookkeeping shared by the stages of one run (module docstring).

  Attributes:
    problem: the ``objective.Problem`` searched.
    config: the ``solve.Config``.
    rollouts: forward rollouts requested so far.
    gradients: linearizations requested so far (one per point).
    best_x, best_f: the best point evaluated, by the paper's cost, and that cost.
    history: rows (stage, iteration, best cost, rollouts, wall s, gradients).
    stages: per ended stage, a dict (method, exit flag, reason, iterations, rollouts, gradients, best cost, wall s).
    finished: unit name -> the points it ended at.
    stopped: None, or why the run stopped early (``"budget"``, ``"interrupted"``).
    needed: for a run the budget stopped, the rollouts the request it refused would have taken it to.
  """

  def __init__(self, problem, config, progress=None, checkpoint=None, resume=None):
    self.problem, self.config, self.progress, self.checkpoint = problem, config, progress, checkpoint
    self.dtype = np.dtype(problem.model.params.t_max.dtype)
    self.rollouts, self.gradients, self.history, self.stages = 0, 0, [], []
    self.best_x, self.best_f = None, np.inf
    self.finished = {}
    self.stopped = None
    self.needed = None  # with stopped == "budget": the rollouts the refused request would have taken the run to
    self.open = None  # the stage in progress: (name, its start)
    before = 0.0
    if resume is not None:
      self.rollouts, self.gradients, before = resume["rollouts"], resume["gradients"], resume["wall_time"]
      self.history = [tuple(h) for h in resume["history"]]
      self.stages = list(resume["stages"])  # copies: the state stays as it was given
      self.finished = {k: [(np.asarray(x, self.dtype), f) for x, f in v] for k, v in resume["finished"].items()}
      self.stopped, self.needed = resume.get("stopped"), resume.get("needed")  # "budget": it ended there
      if resume["best_x"] is not None:
        self.best_x, self.best_f = np.asarray(resume["best_x"], self.dtype), resume["best_f"]
    self.start = time.perf_counter() - before

  def elapsed(self) -> float:
    return time.perf_counter() - self.start

  @property
  def spent(self) -> float:
    """Rollout-equivalents spent: the rollouts and each gradient at ``Config.gradient_price`` rollouts."""
    return self.rollouts + self.config.gradient_price * self.gradients

  def _afford(self, cost):
    budget = self.config.budget
    if budget is not None and self.spent + cost > budget:
      raise OutOfBudget(self.spent + cost)

  def evaluate(self, x):
    """Yields ``Evaluate(x)``; returns the Evaluation and the paper's costs (B,), the best point recorded."""
    self._afford(x.shape[0])
    ev = yield Evaluate(x)
    self.rollouts += x.shape[0]
    walled = objective.walled_cost(ev, self.config.cost)
    self._keep(x, walled)
    return ev, walled

  def linearize(self, x, width):
    """Yields ``Linearize(x, width)``; returns the Linearization, the best point recorded if ``width`` is 0."""
    self._afford(self.config.gradient_price * x.shape[0])
    lin = yield Linearize(x, width)
    self.gradients += x.shape[0]
    if width == 0:  # the exact law's: its evaluation ranks like any other
      self._keep(x, objective.walled_cost(lin.evaluation, self.config.cost))
    return lin

  def _keep(self, x, walled):
    i = int(np.argmin(walled))
    if walled[i] < self.best_f:
      self.best_x, self.best_f = np.asarray(x[i], self.dtype), float(walled[i])

  def record(self, stage, iteration, label=None):
    """A history row of ``stage`` (the run's best so far); the progress callback sees ``label`` (default: the stage)."""
    elapsed = self.elapsed()
    self.history.append((stage, iteration, self.best_f, self.rollouts, elapsed, self.gradients))
    if self.progress is not None:
      self.progress(label or stage, iteration, self.best_f, self.rollouts, elapsed)

  def begin(self, stage):
    """The start of ``stage``: (time, rollouts, gradients); it is the stage in progress until ``end`` ends it."""
    start = time.perf_counter(), self.rollouts, self.gradients
    self.open = stage, start
    return start

  def end(self, stage, flag, reason, iterations, start, best, rollouts=None):
    """Ends ``stage``, begun at ``start``: its row in ``stages`` (``rollouts``: its own, if others shared its
    batches)."""
    t0, r0, g0 = start
    self.open = None
    self.stages.append(
      {
        "method": stage,
        "exit_flag": flag,
        "reason": reason,
        "iterations": iterations,
        "rollouts": self.rollouts - r0 if rollouts is None else rollouts,
        "gradients": self.gradients - g0,
        "best_cost": best,
        "wall_time": time.perf_counter() - t0,
      }
    )

  def stop(self, reason, needed=None):
    """Ends the stage in progress (between two, a row ``"run"``) for ``reason``: exit flag -1, MATLAB's for a run
    stopped from outside.  A run its budget stopped (``needed``: the rollouts its refused request would have taken
    it to) checkpoints there: resumed, it ends where it ended, not running its last unit again."""
    self.stopped, self.needed = reason, needed
    name, start = self.open or ("run", self.begin("run"))
    self.end(name, -1, reason, None, start, self.best_f)
    if reason == "budget":
      self.save()

  def unit(self, name, work):
    """The points (``Point`` list) that the generator ``work()`` returns, run once: a resumed run reads them back."""
    if name not in self.finished:
      self.finish(name, (yield from work()))
    return self.finished[name]

  def finish(self, name, points):
    """Records unit ``name``'s end (its points) and checkpoints."""
    self.finished[name] = [(np.asarray(x, self.dtype), float(f)) for x, f in points]
    self.save()

  def save(self):
    """The run's state to the checkpoint callback."""
    if self.checkpoint is None:
      return
    self.checkpoint(
      {
        "config": dataclasses.asdict(self.config),
        "model": self.problem.model.definition.name,
        "athlete": self.problem.model.athlete.to_dict(),
        "rollouts": self.rollouts,
        "gradients": self.gradients,
        "wall_time": self.elapsed(),
        "history": [list(h) for h in self.history],
        "stages": list(self.stages),  # as they are now: the run goes on appending
        "finished": {k: [(x.tolist(), f) for x, f in v] for k, v in self.finished.items()},
        "best_x": None if self.best_x is None else self.best_x.tolist(),
        "best_f": self.best_f,
        # An interrupted run goes on when resumed; one its budget stopped does not.
        "stopped": self.stopped if self.stopped == "budget" else None,
        "needed": self.needed,
      }
    )


def numbered(stage, n):
  """The names of ``n`` units of ``stage``: ``"stage k/n"``, or the stage's own name if it is one."""
  return [f"{stage} {k + 1}/{n}" if n > 1 else stage for k in range(n)]


# Two timing vectors closer than this fraction of the duration in every timing are one basin (docs/optimizers.md).
BASIN = 0.01


def distinct(points, k, duration):
  """The best ``k`` of ``points`` (``Point``s), one per basin (``BASIN`` of ``duration``)."""
  points = sorted(points, key=lambda p: p[1])
  return [points[i] for i in spread([x for x, _ in points], k, duration)]


def spread(x, k, duration):
  """The indices of the first ``k`` of the points ``x`` (in rank order) that are each farther than ``BASIN`` of
  ``duration``, in some coordinate, from every one picked before."""
  spacing = BASIN * duration
  picked = []
  for i, xi in enumerate(x):
    if len(picked) == k:
      break
    if all(np.max(np.abs(xi - x[j])) > spacing for j in picked):
      picked.append(i)
  return picked
