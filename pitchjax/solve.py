"""``optimize``: where the arm, the objective and the stages of a search meet.

The paper's procedure (section III.B): MATLAB ``particleswarm`` over the 14
timings, then ``patternsearch`` from the swarm's best as a hybrid function,
kept only if it is better.  A search here is a sequence of stages
(``pitchjax.search``: a sample, swarms, pattern search, an augmented
Lagrangian's gradient descent), named by ``Config.method``; each stage starts
from the points the one before it ended at.  Each PSO generation is one
batched rollout of the whole swarm, each pattern-search poll one of its 2N
points, each gradient step one of its line search and one linearization of
all its starts (``pitchjax.objective.Problem``).  Whatever the stages, the
result is the best point evaluated by the paper's cost, so a hybrid keeps
only an improvement.
"""

import contextlib
import dataclasses
import itertools
import threading
import time
from collections.abc import Callable

import jax
import numpy as np

from pitchjax import flight, loads, objective, sim
from pitchjax import timings as timings_lib
from pitchjax.model import Model
from pitchjax.optim import pattern_search, pso
from pitchjax.search import STAGES, pattern
from pitchjax.search import run as run_lib

# The compositions of stages documented and measured (docs/optimizers.md); any sequence of STAGES' names joined
# by "+" runs.
METHODS = (
  "pso",
  "patternsearch",
  "pso+patternsearch",
  "gradient",
  "sample+gradient",
  "pso+gradient",
  "sample+gradient+patternsearch",
  "cmaes+patternsearch",
)
PRESETS = ("matlab", "default", "cmaes")
# How a run drives its swarms: "host", each generation a round trip (its batch through Problem.eval, which a
# driver may share: SideBySide), or "device", the generations inside a lax.while_loop on the device
# (pitchjax.search.swarm; docs/speed.md, "The search loop on the device").
SEARCH_LOOPS = ("host", "device")


@dataclasses.dataclass(frozen=True)
class Config:
  """What decides a run.  ``preset="matlab"`` is MATLAB's defaults.

  Attributes:
    method: the stages, ``pitchjax.search.STAGES``' names joined by ``+``
      (``METHODS``: ``"pso+patternsearch"``, the paper's; ``"sample+gradient"``, ...).
    seed: PRNG seed.
    swarm_size: particles per generation; None for MATLAB's default for the
      problem's dimension (``min(100, 10 nvars)``); the CMA-ES stage's
      population (None: pycma's, ``4 + floor(3 ln nvars)``).
    max_iterations: PSO iteration limit; None for MATLAB's (``200 nvars``).
    max_stall_iterations: PSO stall window.
    function_tolerance: PSO stall test: stop once the best value changed by at
      most this (relative) over the stall window; MATLAB's 1e-6.
    restarts: independent swarms, or CMA-ES runs (new keys); the best is kept.
    parallel_swarms: how many of them run side by side, each generation one
      batch of all their particles; None: swarms all on a GPU or TPU, one at a
      time on a CPU, CMA-ES runs all at once.  Run r's path does not depend on
      it, up to round-off.
    initial_sample: 0 for MATLAB's uniform initial swarm; else each swarm starts
      as the best ``swarm_size`` of this many random timing vectors with
      t_on <= t_off (rounded up to whole swarms, so at least one; counted in
      the rollouts), MATLAB's ``InitialSwarmMatrix``; the sample stage's size.
    complete_poll: poll all 2N points and take the best, instead of the first improving one.
    initial_mesh_size: pattern search's first mesh, in units of each timing's
      scale (MATLAB's ``InitialMeshSize``, 1); smaller keeps a polish local.
    search_loop: ``"host"`` or ``"device"`` (``SEARCH_LOOPS``): where the
      swarms' generations loop; on the device every restart's swarm runs at
      once (``parallel_swarms`` must be None or ``restarts``).
    kernel: how the search's batches roll out, ``"xla"`` or ``"pallas"``
      (``objective.KERNELS``: one Pallas kernel, the chain dynamics, no load limits).
    held_off: MTGs (the model's names, ``Definition.mtgs``) that the CMA-ES
      runs hold off, their pairs at (0, 0): a restriction of that stage, not of
      the problem (the stages after it search every timing). A search told which
      MTG the best point leaves off (internal rotation under a varus limit:
      docs/optimizers.md, "An MTG held off") reaches it far more often.
    off_window: the CMA-ES runs read an MTG whose window is shorter than this
      fraction of the duration as off, its pair at (0, 0), so that off is a band
      of the box, not its measure-zero diagonal; where a window opens, the
      torque peaks jump by the onset's torque (docs/model.md), so no run comes
      to an MTG off by shrinking its window (docs/optimizers.md, "A band of
      off"); 0: none.  As ``held_off``, a restriction of that stage.
    start_points: None, or timing vectors (K, 2 nm) that the first stage (a
      pattern search or the gradient stage) starts from instead of its own (the
      box's middle, random timings, a sample): a search warm-started from
      known optima, e.g. the strike from the fastest pitches'
      (docs/upper-body.md 10.6). The stage takes the best ``polish`` (pattern
      search) or ``starts`` (gradient) of them, one per basin, ranked with a
      point feasible within the report tolerance as feasible (found in other
      arithmetic, an optimum reads a little past its active limits here).
    polish: how many of the points the stage before it ended at pattern search
      polishes, one after another, the best first and one per basin
      (``search.run.distinct``); MATLAB's hybrid function polishes one, the best.
    starts: the gradient stage's starts (random, or the best of the stage
      before it, one per basin), and how many the sample stage hands on.
    gradient_iterations: the gradient stage's steps.
    width: the gradient stage's activation edge (s): 0 for the exact law's
      derivatives, else the smoothed law's.
    gradient_price: a linearization's cost in rollouts, against the budget and
      in the plan: about its cost on this project's CPU at the gradient
      stage's batches (``benchmarks/results/gradients.md`` measures it by
      batch; ``benchmarks/pso_vs_gradient.py`` in each run).
    cost: ``"neg_vx"`` or ``"inverse"``.
    penalty: the search's cost: None for the paper's wall, an infeasible point
      costing more than any feasible one; a weight for an exact penalty, the
      raw cost plus this many units per deg, N m or ms of violation, which the
      swarms can cross (``objective.evaluate_trajectory``).  Either way the
      result is the best point evaluated by the paper's cost.
    budget: the most rollouts of the whole run, a linearization counted at
      ``gradient_price`` (None: no cap); a stage that would pass it ends, and
      so does the run (``Result.budget_spent``).
    load_limits: ``{component: limit}``, bounds on the joint loads' magnitudes
      over the whole pitch (``pitchjax.loads.NAMES``; N, N m), constraints
      like the torque limits; None for none.
    release_limits: ``{angle: (lower, upper)}``, the band each named angle at
      release must lie in (deg): a joint's (the model's coordinates, as its
      ``rom_deg``) or, for the upper body, the trunk's tilt against the vertical
      (``model.TRUNK_TILTS``), a constraint (``objective.release_bounds``); None for none.
    objective: ``"vx"``, the fastest ball toward the batter (the paper's), or
      ``"strike"``, the fastest that crosses the zone (or ``target``), its
      miss at the plate a constraint (``pitchjax.flight``).
    target: with ``"strike"``: None for anywhere in the zone, else a spot
      (``flight.target_of``: ``"middle"``, ``"low-away"``, ``"X,Z"`` in m)
      that the ball's centre must pass within ``target_tolerance`` (m) of.
    integrator, dt, duration: the simulation (duration None: the model's, ``Definition.duration``).
  """

  method: str = "pso+patternsearch"
  seed: int = 0
  swarm_size: int | None = None
  max_iterations: int | None = None
  max_stall_iterations: int = 20
  function_tolerance: float = pso.DEFAULTS.function_tolerance
  restarts: int = 1
  parallel_swarms: int | None = None
  initial_sample: int = 0
  complete_poll: bool = False
  initial_mesh_size: float = pattern_search.DEFAULTS.initial_mesh_size
  search_loop: str = "host"
  kernel: str = "xla"
  held_off: tuple = ()
  off_window: float = 0.0
  start_points: tuple | None = None
  polish: int = 1
  starts: int = 8
  gradient_iterations: int = 40
  width: float = 0.0
  gradient_price: float = 20.0
  cost: str = "neg_vx"
  penalty: float | None = None
  budget: int | None = None
  load_limits: dict | None = None
  release_limits: dict | None = None
  objective: str = "vx"
  target: str | None = None
  target_tolerance: float = 0.05
  integrator: str = sim.DEFAULT_INTEGRATOR
  dt: float = sim.DEFAULT_DT
  duration: float | None = None

  def __post_init__(self):
    stages = self.method.split("+") if isinstance(self.method, str) else [None]
    if not all(name in STAGES for name in stages):
      raise ValueError(f"method must be stages of {tuple(STAGES)} joined by '+' ({METHODS}), got {self.method!r}")
    if "sample" in stages[1:]:
      raise ValueError(f"the sample stage comes first, got {self.method!r}")
    if len(set(stages)) < len(stages):  # a stage is one unit of the checkpoint: a second would read the first back
      raise ValueError(f"each stage runs once in a method, got {self.method!r}")
    if self.search_loop not in SEARCH_LOOPS:
      raise ValueError(f"search_loop must be one of {SEARCH_LOOPS}, got {self.search_loop!r}")
    if self.search_loop == "device" and self.parallel_swarms is not None and self.parallel_swarms < self.restarts:
      raise ValueError("the loop on the device runs every restart's swarm at once: parallel_swarms must be None")
    if not isinstance(self.held_off, (tuple, list)) or not all(isinstance(n, str) for n in self.held_off):
      raise ValueError(f"held_off must be a sequence of MTG names, got {self.held_off!r}")
    object.__setattr__(self, "held_off", tuple(self.held_off))  # a list from JSON (a checkpoint) or TOML
    if self.held_off and "cmaes" not in stages:
      raise ValueError(f"held_off is the CMA-ES runs' restriction: the method needs a cmaes stage, got {self.method!r}")
    if not (_is_number(self.off_window) and 0 <= self.off_window < 1):
      raise ValueError(f"off_window must be a fraction of the duration in [0, 1), got {self.off_window!r}")
    if self.off_window and "cmaes" not in stages:
      raise ValueError(f"off_window is the CMA-ES runs' reading: the method needs a cmaes stage, got {self.method!r}")
    if self.start_points is not None:
      try:
        x = np.asarray(self.start_points, dtype=float)
      except (TypeError, ValueError):
        x = None
      if x is None or x.ndim != 2 or len(x) == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"start_points must be a non-empty list of timing vectors (s), got {self.start_points!r}")
      if stages[0] not in _STARTED:
        raise ValueError(f"start points are for a method that begins with {' or '.join(_STARTED)}, got {self.method!r}")
      object.__setattr__(self, "start_points", tuple(map(tuple, x.tolist())))  # lists from JSON (a checkpoint)
    if self.kernel not in objective.KERNELS:
      raise ValueError(f"kernel must be one of {objective.KERNELS}, got {self.kernel!r}")
    if self.kernel == "pallas" and self.load_limits:
      raise ValueError("the Pallas kernel computes no joint loads: no load limits with kernel='pallas'")
    for name in ("function_tolerance", "initial_mesh_size", "gradient_price"):
      v = getattr(self, name)
      if not (_is_number(v) and v > 0):
        raise ValueError(f"{name} must be a positive number, got {v!r}")
    if not (_is_number(self.width) and self.width >= 0):
      raise ValueError(f"width must be a number of seconds >= 0, got {self.width!r}")
    minimum = {"initial_sample": 0, "seed": 0}
    for name in (
      "seed",
      "max_stall_iterations",
      "restarts",
      "initial_sample",
      "starts",
      "gradient_iterations",
      "polish",
    ):
      v, lo = getattr(self, name), minimum.get(name, 1)
      if not _is_int_at_least(v, lo):
        raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    for name, lo in (("swarm_size", 2), ("max_iterations", 1), ("parallel_swarms", 1), ("budget", 1)):
      v = getattr(self, name)
      if v is not None and not _is_int_at_least(v, lo):
        raise ValueError(f"{name} must be None or an integer >= {lo}, got {v!r}")
    if stages[0] == "sample" and self.initial_sample < 1:
      raise ValueError("the sample stage needs initial_sample >= 1")
    objective.check_penalty(self.penalty)
    loads.limit_vector(self.load_limits)
    if self.release_limits is not None:  # as (lo, hi) floats: a checkpoint's lists give the same configuration back
      object.__setattr__(self, "release_limits", objective.check_release_limits(self.release_limits))
    if self.objective not in objective.OBJECTIVES:
      raise ValueError(f"objective must be one of {objective.OBJECTIVES}, got {self.objective!r}")
    if self.target is not None and self.objective != "strike":
      raise ValueError("a target is for the strike objective: give objective='strike' (--objective strike)")
    aim_of(self)
    # A duration of None is the model's, checked with it; the step is checked here either way.
    sim.steps(self.dt if self.duration is None else self.duration, self.dt)

  @property
  def stages(self) -> list[str]:
    """The method's stages, in order."""
    return self.method.split("+")


# The stages that take points to start from (Config.start_points): they polish what a stage before them ended at.
_STARTED = ("patternsearch", "gradient")


def check_start_points(model: Model, config: Config):
  """Raises ``ValueError`` unless ``config.start_points`` (if any) are ``model``'s timing vectors in its box."""
  if config.start_points is None:
    return
  x = np.asarray(config.start_points)
  duration = model.duration(config.duration)
  if x.shape[1] != model.n_timings:
    name, n = model.definition.name, model.n_timings
    raise ValueError(f"a start point of the {name} model has {n} timings, got {x.shape[1]}")
  if np.any(x < 0) or np.any(x > duration):
    raise ValueError(f"start points' timings must lie in [0, {duration:g}] s, the duration")


def _is_number(v):
  return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _is_int_at_least(v, minimum):
  """Whether ``v`` is an int (not a bool) of at least ``minimum``."""
  return isinstance(v, int) and not isinstance(v, bool) and v >= minimum


def preset(name: str, **overrides) -> Config:
  """A named configuration, with fields overridden.

  ``"matlab"``: the paper's procedure with MATLAB's defaults (a swarm of 100, at
  most 2800 iterations, stall window 20, then opportunistic pattern search).
  ``"default"``: the project's default (``DEFAULT``).
  ``"cmaes"``: the default with many small CMA-ES runs for its swarms (``CMAES``).
  """
  if name == "matlab":
    return Config(**overrides)
  if name in ("default", "cmaes"):
    return Config(**{**(DEFAULT if name == "default" else CMAES), **overrides})
  raise ValueError(f"preset must be one of {PRESETS}, got {name!r}")


# The project's default, chosen by measurement (benchmarks/results/robustness.md,
# docs/optimizers.md): 10 swarms of 100, each started as the best of 2000
# random timings, searching -v_x plus 0.3 m/s per deg, N m or ms of violation
# (an exact penalty, which lets them cross the infeasible ground between
# basins that the paper's wall closes) and stopped once their best moved less
# than 0.1 % in 20 iterations; then pattern search, by the paper's cost, from
# the best feasible points of the 3 best swarms, one per basin.  About 125 000
# rollouts, against the 10.6 M of 256 walled swarms before (issue 21).  At
# most 300 iterations a swarm, so that the plan's bound means something: the
# stall test ended each of the 100 swarms measured within 160.
DEFAULT = {
  "penalty": 0.3,
  "initial_sample": 2000,
  "restarts": 10,
  "function_tolerance": 1e-3,
  "polish": 3,
  "max_iterations": 300,
}
# The default's settings with its swarms replaced by 80 small CMA-ES runs (pycma's population, a first step of
# 0.1 of the box, from random points, side by side; pitchjax.search.cmaes), each stopped by the same stall test:
# the most reliable search measured on the paper's v_x (10 of 10 seeds within 1 % of the best known, where the
# default reaches 3) and the only one that finds feasible strikes, but under a varus limit it ends in poorer basins
# than the swarms (docs/optimizers.md, "The searches over seeds").  About 130 000 rollouts on v_x.
CMAES = {**DEFAULT, "method": "cmaes+patternsearch", "restarts": 80}


@dataclasses.dataclass
class Result:
  """An optimization run.

  Attributes:
    timings: the best timings found.
    evaluation: the objective there (cost, ball velocity, each constraint's violation).
    trajectory: the simulation there (``pitchjax.simulate`` of ``timings``), as NumPy arrays.
    history: one row per iteration of each stage: (stage, iteration, best cost, rollouts so far, wall s,
      linearizations so far);
      the PSO's rows are generations of all the swarms in flight, with the best of every swarm so far.
    stages: per stage: method, exit flag, reason, iterations, rollouts, linearizations, best cost, wall time.
    n_rollouts: forward rollouts in all, with those of a stopped swarm left in a side-by-side batch.
    n_gradients: linearizations in all (values and derivatives of a point: a gradient stage's K starts, each
      step's K points, and with a smoothed law its line search's points).
    wall_time: seconds in all, compilation included.
    config: the configuration.
    dynamics: the model's forward dynamics (``pitchjax.load_model``'s ``dynamics``).
    interrupted: the run was stopped before its end; ``timings`` is the best point reached.
    budget_spent: ``Config.budget`` ended the run.
  """

  timings: timings_lib.Timings
  evaluation: objective.Evaluation
  trajectory: sim.Trajectory
  history: list
  stages: list
  n_rollouts: int
  n_gradients: int
  wall_time: float
  config: Config
  dynamics: str
  interrupted: bool = False
  budget_spent: bool = False


Progress = Callable[[str, int, float, int, float], None]
Checkpoint = Callable[[dict], None]


def optimize(
  model: Model,
  config: Config | None = None,
  progress: Progress | None = None,
  checkpoint: Checkpoint | None = None,
  resume: dict | None = None,
  **overrides,
) -> Result:
  """Optimizes the model's MTG timings (14 for the paper's arm) for the ball's velocity toward the batter.

  The result is the best point evaluated, by the paper's cost (its wall
  between feasible and infeasible points), whatever cost the search used
  (``Config.penalty``).  Interrupted (``KeyboardInterrupt``; the command line
  turns SIGTERM into one), it returns the best point so far, marked
  ``interrupted``.

  Args:
    model: the arm.
    config: a ``Config`` (default: ``preset("default")``); keyword arguments
      override its fields (``optimize(model, method="pso", seed=3)``).
    progress: called after every iteration with (stage, iteration, best cost,
      rollouts so far, seconds so far); with restarts, the PSO's stage reads
      ``"pso, 3/64 swarms done"``.
    checkpoint: called with the run's state, a JSON-able dict, each time a
      unit of work (a swarm, a stage) ends; ``resume`` takes it back.
    resume: a state from ``checkpoint``: the run goes on from there, with the
      configuration it was started with (``config`` and overrides must be None),
      and ends as the uninterrupted run would have.

  Returns:
    The result.

  Raises:
    ValueError: a bad configuration or state.
  """
  if resume is not None:
    if config is not None or overrides:
      raise ValueError("a resumed run keeps its own configuration: give no config or overrides")
    config = checkpoint_config(resume)
    if resume.get("model", "paper") != model.definition.name:
      raise ValueError(f"the checkpoint is of the {resume['model']} model: load that one (--model {resume['model']})")
    if resume.get("athlete", model.athlete.to_dict()) != model.athlete.to_dict():
      raise ValueError(f"the checkpoint is of another athlete ({resume['athlete']}): load that one's model")
  config = dataclasses.replace(config or preset("default"), **overrides)
  check_start_points(model, config)
  problem = objective_of(model, config)
  run = run_lib.Run(problem, config, progress, checkpoint, resume)
  work = _stages(run, jax.random.key(config.seed))
  with _result_compiled_beside(problem):
    try:
      request = next(work, None)
      while request is not None:
        request = _send(work, _answer(problem, request))
    except KeyboardInterrupt:
      if run.best_x is None:
        raise
      run.stop("interrupted")
  return _result(run, problem)


def _stages(run, key):
  """The configuration's stages, in order, each from the points the one before it ended at: a generator of the
  requests (``search.run.Evaluate``, ``Linearize``) the run makes; it ends at the last stage's end or the budget's."""
  if run.stopped == "budget":  # resumed from the state its budget stopped it in: it ended there
    return
  starts = None
  try:
    if run.config.start_points is not None:
      starts = yield from run.unit("start points", lambda: pattern.start(run, run.config.start_points, tolerant=True))
    for name in run.config.stages:
      starts = yield from STAGES[name].run(run, key, starts)
  except run_lib.OutOfBudget as e:
    run.stop("budget", e.args[0])


@contextlib.contextmanager
def _result_compiled_beside(problem):
  """Compiles the result's rollout (``Problem.compile_rollout``) on a thread while the body (a search) runs, and waits
  for it at the body's end: a cold run's costliest program compiles beside the search, not after it (docs/speed.md,
  "A cold run's compiles")."""

  # JAX's settings by context (float64, the default device) are a thread's own: the run's, handed on.
  x64, device = jax.config.jax_enable_x64, jax.config.jax_default_device

  def compile_rollout():
    try:
      with jax.enable_x64(x64), jax.default_device(device):
        problem.compile_rollout()
    except Exception:  # the result's own rollout compiles it again, and raises what this would have
      pass

  thread = threading.Thread(target=compile_rollout, daemon=True)
  thread.start()
  yield
  thread.join()  # not on an error: it propagates at once, the daemon thread left to its compile


def _answer(problem, request):
  """The problem's answer to a run's request."""
  if isinstance(request, run_lib.Linearize):
    return problem.linearize(request.x, request.width)
  return problem.eval(request.x)


def _send(work, answer):
  """The next request that ``work`` (a run's stages) makes, given the answer to its last; None at its end."""
  try:
    return work.send(answer)
  except StopIteration:
    return None


def _result(run, problem, limits=None, factors=None, bands=None) -> Result:
  """The run's ``Result``: its best point, rolled out with its trajectory (``Problem.rollout``, a program of its own:
  the search's leaves the trajectory out).

  Raises:
    ValueError: the budget ended the run before anything was evaluated.
  """
  if run.best_x is None:
    raise ValueError(
      f"the budget ({run.config.budget} rollouts) is below the run's first batch: nothing was evaluated; "
      f"give a budget of at least {run.needed:.0f}"
    )
  optimum = problem.rollout(run.best_x[None], limits, factors, bands)
  evaluation, trajectory = jax.tree.map(lambda a: np.asarray(a)[0], optimum)
  return Result(
    timings=timings_lib.split(run.best_x),
    evaluation=evaluation._replace(cost=np.asarray(run.best_f, evaluation.cost.dtype)),
    trajectory=trajectory,
    history=list(run.history),  # a copy: the run may go on (SideBySide.polish)
    stages=list(run.stages),
    n_rollouts=run.rollouts,
    n_gradients=run.gradients,
    wall_time=run.elapsed(),
    config=run.config,
    dynamics=problem.model.dynamics,
    interrupted=run.stopped == "interrupted",
    budget_spent=run.stopped == "budget",
  )


class SideBySide:
  """Several searches run as one: every batch evaluated holds the pending points of them all.

  The searches may differ in their seeds, load limits and release bands (each
  point is evaluated under its own search's), as the levels of a speed-load
  front (``pitchjax.studies.tradeoff``) and the bands of an arm-slot sweep do, and in the model's parameters
  (``factors``: each point's rollout scales the model by its own search's,
  ``pitchjax.model.scaled``), as the athletes of a sweep do (``pitchjax.sweeps``).  Each goes through the stages it
  would go through alone and ends where it would, up to round-off (a point's
  rollout does not depend on what else is in its batch, but XLA's may differ
  in the last bit between batch shapes).  On a GPU a batch of thousands takes
  about the time of a hundred, so K searches cost little more than one; on a
  CPU they cost what they cost one after another.  Each search may be
  checkpointed as ``optimize`` checkpoints a run (``checkpoints``, ``resumes``):
  resumed, it reads its finished units back and runs the rest side by side
  with the others'.

  Example::

    runs = SideBySide(arm, [solve.preset("default", load_limits={"elbow_varus": v}) for v in (60, 80)])
    first, second = runs.run()
  """

  def __init__(
    self,
    model: Model,
    configs: list[Config],
    progress: Callable | None = None,
    factors: list[dict] | None = None,
    checkpoints: list[Checkpoint | None] | None = None,
    resumes: list[dict | None] | None = None,
  ):
    """``progress``: called after every batch as ``progress(searches done, searches, rollouts, seconds)``, the
    rollouts and seconds since the searches were made.  ``factors``: per search, ``{parameter: factor}`` on
    ``model`` (``model.definition.parameters`` or its groups; the chain dynamics), or None: the model as it is.
    ``checkpoints``, ``resumes``: per search, ``optimize``'s ``checkpoint`` and ``resume`` (or None); a search
    resumed is made with its configuration (the checkpoint's must be the one given).

    Raises:
      ValueError: no configurations, configurations that differ in more than their seeds, load and release limits,
        factors, checkpoints or resumes not one per configuration, a resume of another configuration, or factors
        with a gradient stage (derivatives are of the model as loaded).
    """
    configs = list(configs)
    if not configs:
      raise ValueError("SideBySide needs at least one configuration")
    checkpoints = _one_each(checkpoints, configs, "checkpoints")
    resumes = _one_each(resumes, configs, "resumes")
    for i, (c, state) in enumerate(zip(configs, resumes, strict=True)):
      if state is not None and checkpoint_config(state) != c:
        raise ValueError(f"search {i}'s resume is of another configuration than the one given")
    for c in configs:
      if c.search_loop != "host":
        raise ValueError("side by side, every batch goes through the host: search_loop must be 'host'")
      if batch_key(c) != batch_key(configs[0]):
        raise ValueError("searches side by side may differ in their seeds, load limits and release limits only")
    # One problem for all: it computes every component limited anywhere (the loosest limit stands in as
    # its default; each batch's rows carry their own search's limits).
    union = {}
    for c in configs:
      for name, v in (c.load_limits or {}).items():
        union[name] = max(v, union.get(name, v))
    factors = [{} if f is None else f for f in _one_each(factors, configs, "factors")]
    parameters = tuple(sorted({n for f in factors for n in f}))
    if parameters and batch_key(configs[0], factors=True) is None:
      raise ValueError("a gradient stage differentiates the model as loaded: no factors side by side with one")
    # Likewise every angle held anywhere is read, each row against its own search's bands (+-inf where it holds
    # none); the problem's own are any search's, standing in for none.
    banded = next((c.release_limits for c in configs if c.release_limits), None)
    config = dataclasses.replace(configs[0], load_limits=union or None, release_limits=banded)
    self.problem = objective_of(model, config, parameters)
    # Each search's limits (12,), every row of a batch its own search's; None: nothing limited.
    self.limits = [loads.limit_vector(c.load_limits) for c in configs] if union else [None] * len(configs)
    # And its bands (na, 2), free where it holds none; None: no search holds an angle.
    free = objective.free_bands(model.definition)
    bands = [objective.release_bounds(model.definition, c.release_limits) for c in configs]
    self.bands = [free if b is None else b for b in bands] if banded else bands
    # And its factors (P,) on the problem's parameters (1 where it gives none).
    self.factors = [np.array([f.get(n, 1.0) for n in parameters]) for f in factors]
    self.runs = [
      run_lib.Run(self.problem, c, None, ck, state) for c, ck, state in zip(configs, checkpoints, resumes, strict=True)
    ]
    self.progress, self.start = progress, time.perf_counter()

  def run(self) -> list[Result]:
    """Runs every search's stages; their results, in order."""
    return self._drive({i: _stages(r, jax.random.key(r.config.seed)) for i, r in enumerate(self.runs)})

  def polish(self, starts: dict, stage: str) -> list[Result]:
    """Pattern search of search i from ``starts[i]`` (2 nm,), all side by side, after what they ran; the results.

    ``stage`` names the new stage (once per search).  A search's result is
    still the best point it evaluated: a start no better leaves it as it was.
    """

    def work(run, x):
      try:
        points = yield from run.unit(f"{stage} start", lambda: pattern.start(run, x))
        yield from pattern.polish(run, points, stage)
      except run_lib.OutOfBudget as e:
        run.stop("budget", e.args[0])

    return self._drive({i: work(self.runs[i], x) for i, x in starts.items()})

  def _drive(self, works):
    with _result_compiled_beside(self.problem):
      self._serve(works)
    runs = zip(self.runs, self.limits, self.factors, self.bands, strict=True)
    return [_result(r, self.problem, *inputs) for r, *inputs in runs]

  def _serve(self, works):
    """Answers the searches' requests (``works``, by index) until every one has ended."""
    pending = {i: r for i, w in works.items() if (r := next(w, None)) is not None}
    while pending:
      answers = {}
      # One batch per kind of request: every evaluation, and every linearization of one width.
      kinds = {}
      for i, request in pending.items():
        kinds.setdefault(getattr(request, "width", None), []).append(i)
      for width, members in kinds.items():
        x = np.concatenate([np.asarray(pending[i].x) for i in members])
        rows = [len(pending[i].x) for i in members]
        limits = self._rows(self.limits, members, rows)
        bands = self._rows(self.bands, members, rows)
        if width is None:
          factors = self._rows(self.factors, members, rows)
          answer = _evaluate_in_parts(self.problem, x, limits, factors, bands)
        else:
          answer = jax.tree.map(np.asarray, self.problem.linearize(x, width, limits, bands))
        for i, at, n in zip(members, itertools.accumulate([0, *rows[:-1]]), rows, strict=True):
          answers[i] = jax.tree.map(lambda a, at=at, n=n: a[at : at + n], answer)
      for i in list(pending):
        request = _send(works[i], answers[i])
        if request is None:
          del pending[i]
        else:
          pending[i] = request
      if self.progress is not None:
        rollouts = sum(r.rollouts for r in self.runs)
        self.progress(len(works) - len(pending), len(works), rollouts, time.perf_counter() - self.start)

  @staticmethod
  def _rows(per_search, members, rows):
    """The batch's rows of a per-search input (``limits``, ``factors``, ``bands``): search i's for each of its rows,
    concatenated; None where the searches have none."""
    if per_search[0] is None:
      return None
    return np.concatenate(
      [np.broadcast_to(per_search[i], (n, *per_search[i].shape)) for i, n in zip(members, rows, strict=True)]
    )


def _one_each(given, configs, what) -> list:
  """``given`` (one per configuration, or None: None for each) as a list, refused if not one per configuration."""
  given = [None] * len(configs) if given is None else list(given)
  if len(given) != len(configs):
    raise ValueError(f"one of {what} per configuration: {len(configs)} configurations, {len(given)} {what}")
  return given


def batch_key(config: Config, factors: bool = False):
  """What searches side by side share, hashable: their configuration but seeds, load limits and release limits; None
  for one that cannot run side by side (the loop on the device; a gradient stage, with ``factors``: it differentiates
  the model as loaded)."""
  if config.search_loop != "host" or (factors and "gradient" in config.stages):
    return None
  return dataclasses.replace(config, seed=0, load_limits=None, release_limits=None)


def _evaluate_in_parts(problem, x, limits, factors, bands, largest=8192):
  """``problem.eval(x, limits, factors, bands)`` in parts of at most ``largest`` rows, as even as can be.

  Side by side, the batch's size changes from one call to the next; each part
  is padded to one of a few sizes (``devices.padded_size``), so few programs
  are compiled.
  """
  bounds = np.linspace(0, len(x), -(-len(x) // largest) + 1).astype(int)

  def part(i, j):
    return problem.eval(*(None if a is None else a[i:j] for a in (x, limits, factors, bands)))

  parts = [part(i, j) for i, j in itertools.pairwise(bounds)]
  return jax.tree.map(lambda *a: np.concatenate([np.asarray(b) for b in a]), *parts)


def objective_of(model: Model, config: Config, parameters: tuple = ()) -> objective.Problem:
  """The batch objective a run of ``config`` searches (``parameters``: ``objective.Problem``'s)."""
  return objective.Problem(
    model,
    duration=config.duration,
    dt=config.dt,
    integrator=config.integrator,
    cost=config.cost,
    penalty=config.penalty,
    load_limits=config.load_limits,
    aim=aim_of(config),
    release_limits=config.release_limits,
    parameters=parameters,
    kernel=config.kernel,
  )


def aim_of(config: Config) -> flight.Aim | None:
  """Where a run of ``config`` must put the ball (``flight.Aim``), None for the paper's objective.

  Raises:
    ValueError: a bad target or tolerance.
  """
  if config.objective != "strike":
    return None
  target = None if config.target is None else flight.target_of(config.target)
  aim = flight.Aim(target=target, tolerance=config.target_tolerance)
  flight.check_aim(aim)
  return aim


def checkpoint_config(state: dict) -> Config:
  """The configuration a checkpointed run was started with."""
  try:
    return Config(**state["config"])
  except (KeyError, TypeError) as e:
    raise ValueError(f"not a pitchjax checkpoint: {e}") from None


def plan(config: Config, dim: int) -> list[tuple[str, int]]:
  """The stages of a run of ``config`` over ``dim`` timings, each with the most rollouts it can take (before
  ``Config.budget``; a linearization counted at ``Config.gradient_price``).

  A swarm stops on its stall test long before ``max_iterations`` as a rule:
  the bound is what a run can take, not what it takes.  Given start points
  (``Config.start_points``), their evaluation comes first and the first stage
  polishes them.
  """
  k = 0 if config.start_points is None else len(config.start_points)
  given = [(f"{k} start point(s)", k)] if k else []
  return given + [STAGES[name].plan(config, dim, i == 0 and not given) for i, name in enumerate(config.stages)]
