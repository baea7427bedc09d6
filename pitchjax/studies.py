"""Studies built on the search: the speed-load front.

``tradeoff`` answers the question pitching coaches and surgeons ask: how much
ball speed does a given limit on a joint load cost?  It runs the search
(``pitchjax.optimize``'s default configuration unless told otherwise) without
a limit, then under each of a set of limits on one load component
(``pitchjax.loads.NAMES``), all the limited searches side by side
(``solve.SideBySide``: each generation one batch of every limit's swarms).

A looser limit can never give a slower ball in truth: the tighter limit's
optimum is feasible under it.  Searches fail all the same (a swarm falls into
a basin where the limit does not bind), so the front then polishes a limit's
result from a tighter limit's faster optimum (a warm start) until it is
monotone, and names the limits where the searches alone fell short
(``Front.failures``) instead of hiding them.  Where a search's budget left no
rollout for its warm start, the tighter optimum itself stands for the looser
limit (``Point.taken_from``).

``fronts`` draws several such fronts at once, searches that differ in an angle
held at release (the arm slot in bands, say), every search of them all side by
side: on a GPU, where a batch of thousands costs about what a hundred does, a
study of many fronts costs about one (``benchmarks/band_fronts.py``).
"""

import dataclasses
import functools
import json
import pathlib
from typing import NamedTuple

import numpy as np

from pitchjax import loads, objective, results, solve
from pitchjax import timings as timings_lib

DEFAULT_LOWEST = 40.0  # the default front's tightest varus limit (N m), below the published 64 (pitchjax.literature)
DEFAULT_LEVELS = 8
_SLACK = 1e-3  # m/s: a looser limit's v_x may fall this far below a tighter one's before it counts as a failure


class Point(NamedTuple):
  """One limit of the front.

  Attributes:
    limit: the bound on the component's magnitude (inf: none).
    vx: the best v_x (m/s) reached under it, warm starts included.
    peak: the component's peak magnitude at that optimum.
    feasible: that optimum meets every constraint within the report tolerance.
    result: its ``solve.Result``.
    searched: the v_x that each seed's search reached alone, before warm starts (NaN: infeasible).
    taken_from: None, or the tighter limit whose optimum stands here: faster
      than this limit's own searches and their warm starts, which its budget
      stopped (it meets the tighter limit, so this one).
  """

  limit: float
  vx: float
  peak: float
  feasible: bool
  result: solve.Result
  searched: tuple = ()
  taken_from: float | None = None

  @property
  def alone(self) -> float:
    """The best v_x of its searches alone; -inf if none was feasible."""
    return float(np.max(np.nan_to_num(self.searched, nan=-np.inf), initial=-np.inf))


class Front(NamedTuple):
  """The speed-load front: ``points`` by increasing limit, the unconstrained search last (limit inf)."""

  component: str
  points: list[Point]

  @property
  def failures(self) -> list[float]:
    """The limits whose searches alone all fell short of the front's v_x there (by more than 1e-3 m/s), which
    warm starts from a tighter limit's optimum reached, or that optimum itself (``Point.taken_from``): search
    failures."""
    return [p.limit for p in self.points if p.alone < p.vx - _SLACK]

  @property
  def hits(self) -> list[int]:
    """Per point, how many of its seeds' searches reached within 1 % of its v_x."""
    return [int(np.sum(np.asarray(p.searched) >= p.vx - 0.01 * abs(p.vx))) for p in self.points]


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
  seeds: int = 1,
  progress=None,
  checkpoints=None,
) -> Front:
  """The best v_x (m/s) under each limit on ``component``'s magnitude, and without one.

  The unconstrained searches run first (their peak sets the default
  limits), then every limit's, side by side; each limit and the unconstrained
  are searched ``seeds`` times (seeds ``config.seed``, ``+1``, ...), the best
  kept.  Then pattern search polishes each limit slower than a tighter one
  from the tighter optimum until the front is monotone (all such limits side
  by side); ``Front.failures`` names the limits where the searches alone fell
  short.

  Args:
    model: the arm.
    component: a ``pitchjax.loads.NAMES`` entry.
    limits: the limits (N, N m); None: ``levels(peak, lowest, n_levels)`` from
      the unconstrained optimum's peak.
    config: the search (default: ``solve.preset("default")``); its ``seed``
      is the first seed, its ``load_limits`` are replaced.
    seeds: searches per limit.
    progress: called after every batch as ``progress(phase, searches done,
      searches, rollouts, seconds)``; the phase is ``"unconstrained"`` or
      ``"limits"``, warm starts included.
    checkpoints: None, or a folder where each search writes its state as its
      units of work end (``solve.optimize``'s checkpoint, one file a search):
      a front stopped and run again with the same folder and arguments goes on
      from there (a file of another search is ignored, then overwritten).

  Returns:
    The front.

  Raises:
    ValueError: an unknown component, bad limits or a bad number of seeds.
  """
  (front,) = fronts(
    model,
    component,
    limits,
    [config or solve.preset("default")],
    lowest=lowest,
    n_levels=n_levels,
    seeds=seeds,
    progress=progress,
    checkpoints=checkpoints,
  )
  return front


def fronts(
  model,
  component: str,
  limits,
  configs: list[solve.Config],
  *,
  lowest: float = DEFAULT_LOWEST,
  n_levels: int = DEFAULT_LEVELS,
  seeds: int = 1,
  progress=None,
  checkpoints=None,
) -> list[Front]:
  """``tradeoff``'s front for each of ``configs`` (searches that may differ in their release limits: the same
  limits on ``component`` with an angle held in each of several bands), every search of them all side by side.

  Default limits (``limits`` None) are one grid for all, from the largest of
  the fronts' unconstrained peaks.  Each front is made monotone on its own.
  ``checkpoints``: as ``tradeoff``'s.

  Raises:
    ValueError: as ``tradeoff``; no configurations, or configurations that
      cannot run side by side (``solve.SideBySide``).
  """
  if component not in loads.COMPONENTS:
    raise ValueError(f"no load component {component!r}; the components are {', '.join(loads.NAMES)}")
  if not (isinstance(seeds, int) and not isinstance(seeds, bool) and seeds >= 1):
    raise ValueError(f"seeds must be an integer >= 1, got {seeds!r}")
  if not configs:
    raise ValueError("fronts needs at least one configuration")
  if limits is None:
    _check_levels(lowest, n_levels)  # before the first search
  else:
    limits = np.asarray(limits, dtype=float)
    for v in limits:
      loads.limit_vector({component: float(v)})  # each one checked
  if checkpoints is not None:
    results.check_writable(pathlib.Path(checkpoints), "the searches' checkpoints")  # makes it
  i = loads.NAMES.index(component)
  cost = configs[0].cost

  def side_by_side(phase, bounds):
    """A ``SideBySide`` of ``seeds`` searches per configuration and bound, configuration-major, then bound, then
    seed."""
    searches = [
      dataclasses.replace(c, seed=c.seed + j, load_limits=None if np.isinf(b) else {component: float(b)})
      for c in configs
      for b in bounds
      for j in range(seeds)
    ]
    report = None if progress is None else lambda *a: progress(phase, *a)
    if checkpoints is None:
      return solve.SideBySide(model, searches, report)
    paths = [pathlib.Path(checkpoints) / f"{phase}_{j}.json" for j in range(len(searches))]
    saves = [functools.partial(results.write_json, path) for path in paths]
    return solve.SideBySide(model, searches, report, None, saves, list(map(_resume, paths, searches)))

  def vx(r):
    """A result's v_x, NaN if infeasible."""
    ok = bool(objective.feasible_within_tolerance(r.evaluation))
    return float(objective.forward_velocity(r.evaluation.cost, cost)) if ok else np.nan

  runners = [side_by_side("unconstrained", [np.inf])]
  found = [runners[0].run()]  # per runner, its searches' results
  if limits is None:
    fastest = [
      max(found[0][s * seeds : (s + 1) * seeds], key=lambda r: np.nan_to_num(vx(r), nan=-np.inf))
      for s in range(len(configs))
    ]
    limits = levels(max(float(np.max(r.trajectory.load_peak[:, i])) for r in fastest), lowest, n_levels)
  limits = np.sort(limits)
  runners.append(side_by_side("limits", limits))
  found.append(runners[1].run())
  n = len(limits)
  # Per front, its bounds by increasing value, the unconstrained last: each one's (runner, its searches there).
  groups = [
    [(1, range((s * n + k) * seeds, (s * n + k + 1) * seeds)) for k in range(n)]
    + [(0, range(s * seeds, (s + 1) * seeds))]
    for s in range(len(configs))
  ]

  def best(s, g):
    """Front s's bound g's best search: (its index in its runner, its v_x; -inf if none is feasible)."""
    r, idx = groups[s][g]
    v = np.nan_to_num([vx(found[r][j]) for j in idx], nan=-np.inf)
    return idx[int(np.argmax(v))], float(np.max(v))

  def result(s, g):
    """Front s's bound g's best search's result."""
    return found[groups[s][g][0]][best(s, g)[0]]

  def ahead(s):
    """Per bound of front s, the tighter bound whose optimum beats its own by more than the slack (the fastest so
    far), or None: where the front is not yet monotone."""
    faster, lead = [], 0  # lead: the bound of the fastest optimum under the bounds so far
    for g in range(n + 1):
      faster.append(lead if best(s, lead)[1] > best(s, g)[1] + _SLACK else None)
      if best(s, g)[1] > best(s, lead)[1]:
        lead = g
    return faster

  searched = [[tuple(vx(found[r][j]) for j in idx) for r, idx in front] for front in groups]
  # A limit slower than a tighter one is polished from the tighter optimum, which meets its limit, until every
  # front is monotone (each pass lifts at least the slowest, so as many passes as bounds at most).  Polishing
  # from the next looser optimum instead, which breaks the limit, was tried: pattern search by the paper's cost
  # ended within about 50 polls, no better (docs/loads.md).
  for k in range(1, n + 1):
    todo = [{} for _ in runners]  # per runner, {search: the point it starts from}
    for s in range(len(configs)):
      for g, lead in enumerate(ahead(s)):
        if lead is not None:
          todo[groups[s][g][0]][best(s, g)[0]] = timings_lib.as_array(result(s, lead).timings)
    if not any(todo):
      break
    for r, starts in enumerate(todo):
      if starts:
        found[r] = runners[r].polish(starts, f"warm start {k}")

  # A bound still slower than a tighter one (its warm start stopped by the budget) takes the tighter optimum.
  out = []
  for s in range(len(configs)):
    points = []
    for g, (bound, lead) in enumerate(zip([*limits, np.inf], ahead(s), strict=True)):
      r = result(s, g if lead is None else lead)
      feasible = bool(objective.feasible_within_tolerance(r.evaluation))
      peak = float(np.max(r.trajectory.load_peak[:, i]))
      taken = None if lead is None else float(limits[lead])
      points.append(Point(float(bound), vx(r), peak, feasible, r, searched[s][g], taken))
    out.append(Front(component, points))
  return out


def _resume(path: pathlib.Path, config: solve.Config) -> dict | None:
  """The state a search of ``config`` checkpointed at ``path``, or None (none there, or another search's)."""
  if not path.is_file():
    return None
  state = json.loads(path.read_text())
  return state if solve.checkpoint_config(state) == config else None


def front_table(front: Front) -> list[str]:
  """The front as markdown lines: limit, v_x, the component's peak, feasibility, the cost of each limit, the seeds."""
  unit = loads.COMPONENTS[front.component].unit
  free = front.points[-1].vx
  lines = [
    f"| limit on {front.component} ({unit}) | v_x (m/s) | peak ({unit}) | feasible | v_x lost (m/s) "
    "| best search alone (m/s) | seeds within 1 % | rollouts |",
    "| --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  for p, hits in zip(front.points, front.hits, strict=True):
    limit = "none" if np.isinf(p.limit) else f"{p.limit:.1f}"
    lines.append(
      f"| {limit} | {p.vx:.3f} | {p.peak:.1f} | {'yes' if p.feasible else 'NO'} | {free - p.vx:.3f} | {p.alone:.3f} "
      f"| {hits}/{len(p.searched)} | {p.result.n_rollouts} |"
    )
  return lines


def front_story(front: Front, active) -> list[str]:
  """What each step of the front costs and where its optima sit, as markdown lines.

  ``active``: a function of a ``solve.Result`` to its active constraints'
  names (``pitchjax.results.active_constraints``).
  """
  unit = loads.COMPONENTS[front.component].unit
  lines = [
    f"| limit ({unit}) | v_x (m/s) | m/s per 10 {unit} from the previous | active constraints | "
    "t_on (ms), Table IV's order | t_off (ms) |",
    "| --- | --- | --- | --- | --- | --- |",
  ]
  previous = None
  for p in front.points:
    limit = p.peak if np.isinf(p.limit) else p.limit  # the free optimum stands at its own peak
    slope = "" if previous is None else f"{10 * (p.vx - previous[1]) / (limit - previous[0]):.2f}"
    t = p.result.timings
    on, off = (" ".join(f"{1e3 * v:.1f}" for v in np.asarray(times)) for times in (t.t_on, t.t_off))
    name = "none" if np.isinf(p.limit) else f"{p.limit:.1f}"
    lines.append(f"| {name} | {p.vx:.3f} | {slope} | {'; '.join(active(p.result)) or 'none'} | {on} | {off} |")
    previous = (limit, p.vx)
  return lines
