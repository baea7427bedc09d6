"""Studies built on the search: the speed-load front.

``tradeoff`` answers the question pitching coaches and surgeons ask: how much
ball speed does a given limit on a joint load cost?  It runs the search
(``pitchjax.optimize``, the default configuration unless told otherwise) once
without a limit and once under each of a set of limits on one load component
(``pitchjax.loads.NAMES``), and returns the best v_x reached under each.

A looser limit can never give a slower ball in truth (the tighter limit's
optimum is feasible under it), so a front that is not monotone is a search
failure; ``Front.failures`` names the levels where it happened instead of
hiding them.
"""

import dataclasses
from typing import NamedTuple

import numpy as np

from pitchjax import loads, objective, solve

DEFAULT_LOWEST = 40.0  # the default front's tightest varus limit (N m), below the published 64 (pitchjax.literature)
DEFAULT_LEVELS = 8


class Point(NamedTuple):
  """One search of the front: its limit (inf: none), the result's v_x, its peak of the component, feasibility."""

  limit: float
  vx: float
  peak: float
  feasible: bool
  result: solve.Result


class Front(NamedTuple):
  """The speed-load front: ``points`` by increasing limit, the unconstrained search last (limit inf)."""

  component: str
  points: list[Point]

  @property
  def failures(self) -> list[float]:
    """The limits whose v_x falls short of a tighter limit's (by more than 1e-3 m/s): search failures."""
    out, best = [], -np.inf
    for p in self.points:
      if p.vx < best - 1e-3:
        out.append(p.limit)
      best = max(best, p.vx)
    return out


def levels(peak: float, lowest: float = DEFAULT_LOWEST, n: int = DEFAULT_LEVELS) -> np.ndarray:
  """``n`` limits from ``lowest`` to just under ``peak`` (the unconstrained optimum's), evenly spaced.

  Raises:
    ValueError: ``lowest`` not below ``peak``, or fewer than 2 levels.
  """
  _check_levels(lowest, n)
  if not lowest < peak:
    raise ValueError(f"the lowest limit {lowest!r} must be below the unconstrained peak {peak:.1f}")
  return np.linspace(lowest, peak, n + 1)[:-1]


def _check_levels(lowest, n):
  if not (isinstance(n, int) and n >= 2):
    raise ValueError(f"a front needs at least 2 levels, got {n!r}")
  if not (isinstance(lowest, (int, float)) and lowest > 0):
    raise ValueError(f"the lowest limit must be a positive number, got {lowest!r}")


def tradeoff(
  model,
  component: str = "elbow_varus",
  limits=None,
  config: solve.Config | None = None,
  *,
  lowest: float = DEFAULT_LOWEST,
  n_levels: int = DEFAULT_LEVELS,
  progress=None,
) -> Front:
  """The best v_x (m/s) under each limit on ``component``'s magnitude: one search per limit, then the unconstrained.

  Args:
    model: the arm.
    component: a ``pitchjax.loads.NAMES`` entry.
    limits: the limits (N, N m); None: ``levels(peak, lowest, n_levels)`` from
      the unconstrained optimum's peak.
    config: the search (default: ``solve.DEFAULT``); its ``load_limits`` are replaced.
    progress: called as ``progress(limit, point)`` after each search.

  Returns:
    The front.

  Raises:
    ValueError: an unknown component, or bad limits.
  """
  if component not in loads.COMPONENTS:
    raise ValueError(f"no load component {component!r}; the components are {', '.join(loads.NAMES)}")
  config = config or solve.DEFAULT
  if limits is None:
    _check_levels(lowest, n_levels)  # before the first search
  else:
    limits = np.asarray(limits, dtype=float)
    for v in limits:
      loads.limit_vector({component: float(v)})  # each one checked
  i = loads.NAMES.index(component)

  def search(limit):
    c = dataclasses.replace(config, load_limits=None if np.isinf(limit) else {component: float(limit)})
    r = solve.optimize(model, c)
    vx = float(objective.forward_velocity(r.evaluation.cost, c.cost))
    peak = float(np.max(r.trajectory.load_peak[:, i]))
    point = Point(float(limit), vx, peak, bool(objective.feasible_within_tolerance(r.evaluation)), r)
    if progress is not None:
      progress(limit, point)
    return point

  free = search(np.inf)
  limits = levels(free.peak, lowest, n_levels) if limits is None else np.sort(limits)
  return Front(component, [search(limit) for limit in limits] + [free])


def front_table(front: Front) -> list[str]:
  """The front as markdown lines: limit, v_x, the component's peak, feasibility, the cost of each limit."""
  unit = loads.COMPONENTS[front.component].unit
  free = front.points[-1].vx
  lines = [
    f"| limit on {front.component} ({unit}) | v_x (m/s) | peak ({unit}) | feasible | v_x lost (m/s) | rollouts |",
    "| --- | --- | --- | --- | --- | --- |",
  ]
  for p in front.points:
    limit = "none" if np.isinf(p.limit) else f"{p.limit:.1f}"
    lines.append(
      f"| {limit} | {p.vx:.3f} | {p.peak:.1f} | {'yes' if p.feasible else 'NO'} | {free - p.vx:.3f} | "
      f"{p.result.n_rollouts} |"
    )
  return lines
