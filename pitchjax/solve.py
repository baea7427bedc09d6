"""``optimize``: where the arm, the objective and the optimizers meet.

The paper's procedure (section III.B): MATLAB ``particleswarm`` over the 14
timings, then ``patternsearch`` from the swarm's best as a hybrid function,
kept only if it is better.  Here each PSO generation is one batched rollout of
the whole swarm and each pattern-search poll one batched rollout of its 2N
points (``pitchjax.objective.Problem``).  The project's default (``DEFAULT``)
runs several swarms on an exact penalty and polishes the best few of their
ends; whatever the stages, the result is the best point evaluated by the
paper's cost, so a hybrid keeps only an improvement.

The gradient methods: ``"gradient"`` runs projected Adam (or L-BFGS) from K
random starts as one batch; ``"pso+gradient"`` refines the swarm's best with
it instead of pattern search, kept only if it is better.  They descend the
smoothed model's penalized cost (``objective.penalized_cost``) and rank their
iterates by the exact model's cost, one forward rollout each, so that every
method's result is judged by the same objective.
"""

import dataclasses
import functools
import itertools
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from pitchjax import flight, loads, mtg, objective, paper, sim
from pitchjax import timings as timings_lib
from pitchjax.model import Model
from pitchjax.optim import gradient, pattern_search, pso

METHODS = ("pso", "patternsearch", "pso+patternsearch", "gradient", "pso+gradient")
PRESETS = ("matlab", "default")
# How a run drives its swarms: "host", each generation a round trip (its batch through Problem.eval, which a
# driver may share: SideBySide), or "device", the generations inside a lax.while_loop on the device, DEVICE_CHUNK
# at a time, the host seeing progress (and the budget) between chunks (docs/speed.md, "The search loop on the
# device").
SEARCH_LOOPS = ("host", "device")
DEVICE_CHUNK = 25

_PSO_REASONS = {pso.MAX_ITERATIONS: "max iterations", pso.STALLED: "stall: relative change below FunctionTolerance"}
_PS_REASONS = {
  pattern_search.MESH_TOLERANCE: "mesh size below MeshTolerance",
  pattern_search.MAX_ITERATIONS: "max iterations",
  pattern_search.MAX_EVALUATIONS: "max function evaluations",
}


@dataclasses.dataclass(frozen=True)
class Config:
  """What decides a run.  ``preset="matlab"`` is MATLAB's defaults for 14 variables.

  Attributes:
    method: ``"pso"``, ``"patternsearch"`` or ``"pso+patternsearch"``.
    seed: PRNG seed.
    swarm_size: particles per generation.
    max_iterations: PSO iteration limit.
    max_stall_iterations: PSO stall window.
    function_tolerance: PSO stall test: stop once the best value changed by at
      most this (relative) over the stall window; MATLAB's 1e-6.
    restarts: independent swarms (new keys); the best is kept.
    parallel_swarms: how many of them run side by side, each generation one
      batch of all their particles; None: all on a GPU or TPU, one at a time
      on a CPU.  Swarm r's path does not depend on it, up to round-off.
    initial_sample: 0 for MATLAB's uniform initial swarm; else each swarm starts
      as the best ``swarm_size`` of this many random timing vectors with
      t_on <= t_off (rounded up to whole swarms, so at least one; counted in
      the rollouts), MATLAB's ``InitialSwarmMatrix``.
    complete_poll: poll all 2N points and take the best, instead of the first improving one.
    initial_mesh_size: pattern search's first mesh, in units of each timing's
      scale (MATLAB's ``InitialMeshSize``, 1); smaller keeps a polish local.
    search_loop: ``"host"`` or ``"device"`` (``SEARCH_LOOPS``): where the
      swarms' generations loop; on the device every restart's swarm runs at
      once (``parallel_swarms`` must be None or ``restarts``).
    kernel: how the search's batches roll out, ``"xla"`` or ``"pallas"``
      (``objective.KERNELS``: one Pallas kernel, the chain dynamics, no load limits).
    polish: how many swarms' ends pattern search polishes, one after another,
      the best first and one per basin (``_Run._polish_starts``); MATLAB's
      hybrid function polishes one, the best.
    optimizer: the gradient methods' optax optimizer, ``"adam"`` or ``"lbfgs"``.
    starts: random starts of ``"gradient"`` (``"pso+gradient"`` starts from the swarm's best).
    gradient_iterations: steps of the gradient methods.
    learning_rate: their step, as a fraction of each timing's range.
    width: their activation edge width (s).
    cost: ``"neg_vx"`` or ``"inverse"``.
    penalty: the search's cost: None for the paper's wall, an infeasible point
      costing more than any feasible one; a weight for an exact penalty, the
      raw cost plus this many units per deg, N m or ms of violation, which the
      swarms can cross (``objective.evaluate_trajectory``).  Either way the
      result is the best point evaluated by the paper's cost.
    budget: the most rollouts of the whole run (None: no cap); a stage that
      would pass it ends, and so does the run (``Result.budget_spent``).
    load_limits: ``{component: limit}``, bounds on the joint loads' magnitudes
      over the whole pitch (``pitchjax.loads.NAMES``; N, N m), constraints
      like the torque limits; None for none.
    objective: ``"vx"``, the fastest ball toward the batter (the paper's), or
      ``"strike"``, the fastest that crosses the zone (or ``target``), its
      miss at the plate a constraint (``pitchjax.flight``).
    target: with ``"strike"``: None for anywhere in the zone, else a spot
      (``flight.target_of``: ``"middle"``, ``"low-away"``, ``"X,Z"`` in m)
      that the ball's centre must pass within ``target_tolerance`` (m) of.
    integrator, dt, duration: the simulation.
  """

  method: str = "pso+patternsearch"
  seed: int = 0
  swarm_size: int = pso.default_swarm_size(timings_lib.SIZE)
  max_iterations: int = pso.default_max_iterations(timings_lib.SIZE)
  max_stall_iterations: int = 20
  function_tolerance: float = pso.DEFAULTS.function_tolerance
  restarts: int = 1
  parallel_swarms: int | None = None
  initial_sample: int = 0
  complete_poll: bool = False
  initial_mesh_size: float = pattern_search.DEFAULTS.initial_mesh_size
  search_loop: str = "host"
  kernel: str = "xla"
  polish: int = 1
  optimizer: str = "adam"
  starts: int = 8
  gradient_iterations: int = 100
  learning_rate: float = gradient.DEFAULTS.learning_rate
  width: float = mtg.DEFAULT_WIDTH
  cost: str = "neg_vx"
  penalty: float | None = None
  budget: int | None = None
  load_limits: dict | None = None
  objective: str = "vx"
  target: str | None = None
  target_tolerance: float = 0.05
  integrator: str = sim.DEFAULT_INTEGRATOR
  dt: float = sim.DEFAULT_DT
  duration: float = paper.DURATION

  def __post_init__(self):
    if self.method not in METHODS:
      raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
    if self.search_loop not in SEARCH_LOOPS:
      raise ValueError(f"search_loop must be one of {SEARCH_LOOPS}, got {self.search_loop!r}")
    if self.search_loop == "device" and self.parallel_swarms is not None and self.parallel_swarms < self.restarts:
      raise ValueError("the loop on the device runs every restart's swarm at once: parallel_swarms must be None")
    if self.kernel not in objective.KERNELS:
      raise ValueError(f"kernel must be one of {objective.KERNELS}, got {self.kernel!r}")
    if self.kernel == "pallas" and self.load_limits:
      raise ValueError("the Pallas kernel computes no joint loads: no load limits with kernel='pallas'")
    if self.optimizer not in gradient.OPTIMIZERS:
      raise ValueError(f"optimizer must be one of {gradient.OPTIMIZERS}, got {self.optimizer!r}")
    for name in ("function_tolerance", "learning_rate", "width", "initial_mesh_size"):
      v = getattr(self, name)
      if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive number, got {v!r}")
    minimum = {"swarm_size": 2, "initial_sample": 0, "seed": 0}
    for name in (
      "seed",
      "swarm_size",
      "max_iterations",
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
    for name in ("parallel_swarms", "budget"):
      v = getattr(self, name)
      if v is not None and not _is_int_at_least(v, 1):
        raise ValueError(f"{name} must be None or an integer >= 1, got {v!r}")
    objective.check_penalty(self.penalty)
    loads.limit_vector(self.load_limits)
    if self.objective not in objective.OBJECTIVES:
      raise ValueError(f"objective must be one of {objective.OBJECTIVES}, got {self.objective!r}")
    if self.target is not None and self.objective != "strike":
      raise ValueError("a target is for the strike objective: give objective='strike' (--objective strike)")
    aim_of(self)
    sim.steps(self.duration, self.dt)


def _is_int_at_least(v, minimum):
  """Whether ``v`` is an int (not a bool) of at least ``minimum``."""
  return isinstance(v, int) and not isinstance(v, bool) and v >= minimum


def preset(name: str, **overrides) -> Config:
  """A named configuration, with fields overridden.

  ``"matlab"``: the paper's procedure with MATLAB's defaults (a swarm of 100, at
  most 2800 iterations, stall window 20, then opportunistic pattern search).
  ``"default"``: the project's default (``DEFAULT``).
  """
  if name == "matlab":
    return Config(**overrides)
  if name == "default":
    return Config(**{**DEFAULT, **overrides})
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


@dataclasses.dataclass
class Result:
  """An optimization run.

  Attributes:
    timings: the best timings found.
    evaluation: the objective there (cost, ball velocity, each constraint's violation).
    trajectory: the simulation there (``pitchjax.simulate`` of ``timings``), as NumPy arrays.
    history: one row per iteration of each stage: (stage, iteration, best cost, rollouts so far, wall s);
      the PSO's rows are generations of all the swarms in flight, with the best of every swarm so far.
    stages: per stage: method, exit flag, reason, iterations, rollouts, best cost, wall time.
    n_rollouts: forward rollouts in all, with those of a stopped swarm left in a side-by-side batch.
    n_gradients: gradient evaluations in all (one per start and step of a gradient method).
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
  """Optimizes the 14 MTG timings for the ball's velocity toward the batter.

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
    if resume.get("athlete", model.athlete.to_dict()) != model.athlete.to_dict():
      raise ValueError(f"the checkpoint is of another athlete ({resume['athlete']}): load that one's model")
  config = dataclasses.replace(config or preset("default"), **overrides)
  problem = objective_of(model, config)
  run = _Run(problem, config, progress, checkpoint, resume)
  work = run.stages_of(jax.random.key(config.seed))
  try:
    batch = next(work, None)
    while batch is not None:
      batch = _send(work, problem.eval(batch))
  except KeyboardInterrupt:
    if run.best_x is None:
      raise
    run.stop("interrupted")
  return run.result(problem.rollout(run.best_x[None]))


def _send(work, evaluation):
  """The next batch that ``work`` (a ``_Run`` generator) asks for, given the evaluation of its last; None at its end."""
  try:
    return work.send(evaluation)
  except StopIteration:
    return None


class SideBySide:
  """Several searches run as one: every batch evaluated holds the pending points of them all.

  The searches may differ in their seeds and load limits (each point is
  evaluated under its own search's limits), as the levels of a speed-load
  front do (``pitchjax.studies.tradeoff``), and in the model's parameters
  (``factors``: each point's rollout scales the model by its own search's,
  ``pitchjax.model.scaled``), as the athletes of a sweep do (``pitchjax.sweeps``).  Each goes through the stages it
  would go through alone and ends where it would, up to round-off (a point's
  rollout does not depend on what else is in its batch, but XLA's may differ
  in the last bit between batch shapes).  On a GPU a batch of thousands takes
  about the time of a hundred, so K searches cost little more than one; on a
  CPU they cost what they cost one after another.  Not checkpointed.

  Example::

    runs = SideBySide(arm, [solve.preset("default", load_limits={"elbow_varus": v}) for v in (60, 80)])
    first, second = runs.run()
  """

  def __init__(
    self, model: Model, configs: list[Config], progress: Callable | None = None, factors: list[dict] | None = None
  ):
    """``progress``: called after every batch as ``progress(searches done, searches, rollouts, seconds)``, the
    rollouts and seconds since the searches were made.  ``factors``: per search, ``{parameter: factor}`` on
    ``model`` (``pitchjax.model.PARAMETERS`` or its groups; the chain dynamics), or None: the model as it is.

    Raises:
      ValueError: no configurations, a gradient method, configurations that differ in more than
        their seeds and load limits, or factors not one per configuration.
    """
    configs = list(configs)
    if not configs:
      raise ValueError("SideBySide needs at least one configuration")
    for c in configs:
      if c.method.endswith("gradient"):
        raise ValueError(f"side by side runs swarms and pattern searches only, not {c.method!r}")
      if c.search_loop != "host":
        raise ValueError("side by side, every batch goes through the host: search_loop must be 'host'")
      if dataclasses.replace(c, seed=0, load_limits=None) != dataclasses.replace(configs[0], seed=0, load_limits=None):
        raise ValueError("searches side by side may differ in their seeds and load limits only")
    # One problem for all: it computes every component limited anywhere (the loosest limit stands in as
    # its default; each batch's rows carry their own search's limits).
    union = {}
    for c in configs:
      for name, v in (c.load_limits or {}).items():
        union[name] = max(v, union.get(name, v))
    factors = [{}] * len(configs) if factors is None else list(factors)
    if len(factors) != len(configs):
      raise ValueError(f"one factors table per configuration: {len(configs)} configurations, {len(factors)} tables")
    parameters = tuple(sorted({n for f in factors for n in f}))
    config = dataclasses.replace(configs[0], load_limits=union or None)
    self.problem = objective_of(model, config, parameters)
    # Each search's limits (12,), every row of a batch its own search's; None: nothing limited.
    self.limits = [loads.limit_vector(c.load_limits) for c in configs] if union else [None] * len(configs)
    # And its factors (P,) on the problem's parameters (1 where it gives none).
    self.factors = [np.array([f.get(n, 1.0) for n in parameters]) for f in factors]
    self.runs = [_Run(self.problem, c, None, None, None) for c in configs]
    self.progress, self.start = progress, time.perf_counter()

  def run(self) -> list[Result]:
    """Runs every search's stages; their results, in order."""
    return self._drive({i: r.stages_of(jax.random.key(r.config.seed)) for i, r in enumerate(self.runs)})

  def polish(self, starts: dict, stage: str) -> list[Result]:
    """Pattern search of search i from ``starts[i]`` (14,), all side by side, after what they ran; the results.

    ``stage`` names the new stage (once per search).  A search's result is
    still the best point it evaluated: a start no better leaves it as it was.
    """

    def work(run, x):
      try:
        xf = yield from run.unit(f"{stage} start", lambda: run.start_point(x))
        yield from run.polish([xf], stage)
      except _OutOfBudget:
        run.stop("budget")

    return self._drive({i: work(self.runs[i], x) for i, x in starts.items()})

  def _drive(self, works):
    pending = {i: b for i, w in works.items() if (b := next(w, None)) is not None}
    while pending:
      order = list(pending)
      x = np.concatenate([np.asarray(pending[i]) for i in order])
      limits = None
      if self.problem.load_limits is not None:
        limits = np.concatenate([np.broadcast_to(self.limits[i], (len(pending[i]), loads.SIZE)) for i in order])
      factors = np.concatenate(
        [np.broadcast_to(self.factors[i], (len(pending[i]), self.factors[i].size)) for i in order]
      )
      ev = _evaluate_in_parts(self.problem, x, limits, factors)
      at = 0
      for i in order:
        n = len(pending[i])
        batch = _send(works[i], jax.tree.map(lambda a, at=at, n=n: a[at : at + n], ev))
        at += n
        if batch is None:
          del pending[i]
        else:
          pending[i] = batch
      if self.progress is not None:
        rollouts = sum(r.rollouts for r in self.runs)
        self.progress(len(works) - len(pending), len(works), rollouts, time.perf_counter() - self.start)
    runs = zip(self.runs, self.limits, self.factors, strict=True)
    return [r.result(self.problem.rollout(r.best_x[None], limits, factors)) for r, limits, factors in runs]


def _evaluate_in_parts(problem, x, limits, factors, largest=8192):
  """``problem.eval(x, limits, factors)`` in parts of at most ``largest`` rows, as even as can be.

  Side by side, the batch's size changes from one call to the next; each part
  is padded to one of a few sizes (``devices.padded_size``), so few programs
  are compiled.
  """
  bounds = np.linspace(0, len(x), -(-len(x) // largest) + 1).astype(int)
  parts = [
    problem.eval(x[i:j], None if limits is None else limits[i:j], factors[i:j]) for i, j in itertools.pairwise(bounds)
  ]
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


def plan(config: Config) -> list[tuple[str, int]]:
  """The stages of a run of ``config``, each with the most rollouts it can take (before ``Config.budget``).

  A swarm stops on its stall test long before ``max_iterations`` as a rule:
  the bound is what a run can take, not what it takes.
  """
  c, stages = config, []
  if c.method.startswith("pso"):
    sample = _sample_size(c)
    parallel = min(c.restarts, parallel_swarms(c))
    # Side by side, a slot's swarm may stop while the batch runs on for the others.
    per_swarm = sample + c.swarm_size * (c.max_iterations + 1)
    started = f", each the best of {sample} random timings" if sample else ""
    stages.append(
      (f"{c.restarts} swarm(s) of {c.swarm_size}{started}", -(-c.restarts // parallel) * parallel * per_swarm)
    )
  if c.method.endswith("gradient"):
    starts = c.starts if c.method == "gradient" else 1
    stages.append(
      (f"{c.optimizer} from {starts} start(s), {c.gradient_iterations} steps", starts * c.gradient_iterations)
    )
  elif c.method.endswith("patternsearch"):
    polish = c.polish if c.method.startswith("pso") else 1
    most = pattern_search.default_limits(timings_lib.SIZE)[1]
    stages.append((f"pattern search from {polish} point(s)", polish * most + int(c.method == "patternsearch")))
  return stages


def parallel_swarms(config: Config) -> int:
  """``config.parallel_swarms``, or by default all restarts on an accelerator and one on a CPU.

  A GPU runs a batch of thousands in about the time of a hundred; a CPU runs
  no more rollouts per second in a larger batch (benchmarks/results/throughput.md).
  """
  if config.parallel_swarms is not None:
    return config.parallel_swarms
  return 1 if jax.default_backend() == "cpu" else config.restarts


def _sample_size(config):
  """A swarm's initial sample: ``initial_sample`` rounded up to whole swarms (0 for MATLAB's uniform start)."""
  return -(-config.initial_sample // config.swarm_size) * config.swarm_size


def _argmin(x, f):
  """The (x, f) of the lowest of the values ``f`` (B,) at the points ``x`` (B, D)."""
  i = int(np.argmin(f))
  return np.asarray(x[i]), float(f[i])


@jax.jit
def _split(keys):
  """Each swarm's key, split: (the key it keeps, the key of this generation)."""
  pairs = jax.vmap(jax.random.split)(keys)
  return pairs[:, 0], pairs[:, 1]


# pso's functions over a stack of swarms, one per slot.
_ask = jax.jit(jax.vmap(pso.ask, in_axes=(0, 0, None)))
_tell = jax.jit(jax.vmap(pso.tell, in_axes=(0, 0, 0, None)))
_exit_flag = jax.jit(jax.vmap(pso.exit_flag, in_axes=(0, None, None)))


@functools.cache
def _device_loop(costs, p: pso.Params, max_stall: int):
  """Jitted: up to ``n`` PSO generations of a stack of swarms inside ``lax.while_loop``, ending early once every
  swarm has stopped; the keys, states, exit flags, each swarm's best point by the paper's cost and its cost, and the
  generations run.  ``costs``: ``objective.Problem.device_costs()``."""

  def generation(carry):
    keys, state, flags, end_x, end_f, done = carry
    keys, k = _split(keys)
    x, asked = _ask(k, state, p)
    search, walled = (c.reshape(x.shape[:2]) for c in costs(x.reshape(-1, x.shape[-1])))
    told = _tell(asked, x, search, p)
    running = flags == pso.RUNNING
    # A swarm that has stopped keeps its state (its rows were evaluated all the same).
    state = jax.tree.map(
      lambda new, old: jnp.where(running.reshape((-1,) + (1,) * (new.ndim - 1)), new, old), told, state
    )
    best = jnp.argmin(walled, axis=1)
    f = jnp.take_along_axis(walled, best[:, None], axis=1)[:, 0]
    better = running & (f < end_f)
    end_x = jnp.where(better[:, None], x[jnp.arange(x.shape[0]), best], end_x)
    end_f = jnp.where(better, f, end_f)
    flags = jnp.where(running, _exit_flag(state, max_stall, p), flags)
    return keys, state, flags, end_x, end_f, done + 1

  def loop(keys, state, flags, end_x, end_f, n):
    def more(carry):
      return jnp.any(carry[2] == pso.RUNNING) & (carry[-1] < n)

    return jax.lax.while_loop(more, generation, (keys, state, flags, end_x, end_f, jnp.asarray(0)))

  return jax.jit(loop)


class _OutOfBudget(Exception):
  """The next batch would take the run past ``Config.budget``."""


class _Run:
  """The bookkeeping shared by the stages: rollouts, the best point, history, progress, checkpoints.

  A run is a sequence of units of work (a swarm, a stage), each deterministic
  given the seed.  When one ends, its output and the bookkeeping go to the
  ``checkpoint`` callback as one JSON-able state; a run resumed from that
  state reads the outputs of the units it has instead of running them again.
  """

  def __init__(self, problem, config, progress, checkpoint, resume):
    self.problem, self.config, self.progress, self.checkpoint = problem, config, progress, checkpoint
    self.dtype = np.dtype(problem.model.params.t_max.dtype)
    self.rollouts, self.gradients, self.history, self.stages = 0, 0, [], []
    self.best_x, self.best_f = None, np.inf  # the best point evaluated, by the paper's cost
    self.finished = {}  # unit name -> (x, f) it ended at
    self.stopped = None  # "budget" or "interrupted"
    self.open = None  # the stage in progress: (name, its start)
    before = 0.0
    if resume is not None:
      self.rollouts, self.gradients, before = resume["rollouts"], resume["gradients"], resume["wall_time"]
      self.history = [tuple(h) for h in resume["history"]]
      self.stages = resume["stages"]
      self.finished = {k: (np.asarray(x, self.dtype), f) for k, (x, f) in resume["finished"].items()}
      if resume["best_x"] is not None:
        self.best_x, self.best_f = np.asarray(resume["best_x"], self.dtype), resume["best_f"]
    self.start = time.perf_counter() - before

  def elapsed(self):
    return time.perf_counter() - self.start

  def stages_of(self, key):
    """The configuration's stages, in order; a later stage starts from the best point of the earlier ones.

    A generator, like every method here that evaluates points: it yields each
    batch (B, 14) it needs evaluated and is sent back the batch's
    ``objective.Evaluation``, so that a driver may evaluate the batches of
    several runs as one (``SideBySide``).
    """
    c, problem = self.config, self.problem
    try:
      if c.method.startswith("pso"):
        yield from self.unit("pso", lambda: self.pso(key))
      if c.method == "patternsearch":  # MATLAB's patternsearch needs an x0: the middle of the box
        yield from self.unit("start", lambda: self.start_point(0.5 * (problem.lower + problem.upper)))
      if c.method == "gradient":
        u = jax.random.uniform(key, (c.starts, problem.lower.size))
        yield from self.unit("gradient", lambda: self.gradient(problem.lower + u * (problem.upper - problem.lower)))
      elif c.method.endswith("gradient"):
        x = self.finished["pso"][0]
        yield from self.unit("gradient", lambda: self.gradient(x[None]))
      elif c.method.endswith("patternsearch"):
        starts = self._polish_starts() if c.method.startswith("pso") else [self.finished["start"]]
        yield from self.polish(starts, "patternsearch")
    except _OutOfBudget:
      self.stop("budget")

  def start_point(self, x):
    """The point ``x`` and its cost: a pattern search's start."""
    x = np.asarray(x, self.dtype)
    _, walled = yield from self.eval(x[None])
    return x, float(walled[0])

  def polish(self, starts, stage):
    """Pattern search from each of ``starts`` ((x, f) pairs), one unit each, named after ``stage``."""
    for k, (x, f) in enumerate(starts):
      name = f"{stage} {k + 1}/{len(starts)}" if len(starts) > 1 else stage
      yield from self.unit(name, lambda x=x, f=f, name=name: self.pattern_search(x, f, name))

  def result(self, optimum) -> Result:
    """The run's ``Result``, given ``optimum``: the problem's ``rollout`` of the best point, a batch of one.

    The trajectory's is a program of its own (the search's leaves the
    trajectory out, ``objective._evaluator`` says why).
    """
    evaluation, trajectory = jax.tree.map(lambda a: np.asarray(a)[0], optimum)
    return Result(
      timings=timings_lib.split(self.best_x),
      evaluation=evaluation._replace(cost=np.asarray(self.best_f, evaluation.cost.dtype)),
      trajectory=trajectory,
      history=list(self.history),  # a copy: the run may go on (SideBySide.polish)
      stages=list(self.stages),
      n_rollouts=self.rollouts,
      n_gradients=self.gradients,
      wall_time=self.elapsed(),
      config=self.config,
      dynamics=self.problem.model.dynamics,
      interrupted=self.stopped == "interrupted",
      budget_spent=self.stopped == "budget",
    )

  def _polish_starts(self):
    """The swarms' ends that pattern search polishes: the ``Config.polish`` best, one per basin.

    Each swarm's end is its best point by the paper's cost; two ends closer
    than 1 % of the range in every timing count as one basin.
    """
    ends = sorted((xf for name, xf in self.finished.items() if name.startswith("pso")), key=lambda xf: xf[1])
    picked = []
    for x, f in ends:
      if len(picked) == self.config.polish:
        break
      if all(np.max(np.abs(x - y)) > 0.01 * self.problem.duration for y, _ in picked):
        picked.append((x, f))
    return picked

  def stop(self, reason):
    """Ends the stage in progress (between two, a row ``"run"``) for ``reason``: exit flag -1, MATLAB's for a run
    stopped from outside."""
    self.stopped = reason
    name, start = self.open or ("run", self._mark("run"))
    self._stage(name, -1, reason, None, start, self.best_f)

  def unit(self, name, work):
    """The (x, f) that the generator ``work()`` returns, run once: a resumed run reads it back."""
    if name not in self.finished:
      self.finish(name, (yield from work()))
    return self.finished[name]

  def finish(self, name, xf):
    """Records unit ``name``'s end (x, f) and checkpoints."""
    x, f = xf
    self.finished[name] = (np.asarray(x, self.dtype), float(f))
    self.save()

  def save(self):
    """The run's state to the checkpoint callback."""
    if self.checkpoint is None:
      return
    self.checkpoint(
      {
        "config": dataclasses.asdict(self.config),
        "athlete": self.problem.model.athlete.to_dict(),
        "rollouts": self.rollouts,
        "gradients": self.gradients,
        "wall_time": self.elapsed(),
        "history": [list(h) for h in self.history],
        "stages": self.stages,
        "finished": {k: (x.tolist(), f) for k, (x, f) in self.finished.items()},
        "best_x": None if self.best_x is None else self.best_x.tolist(),
        "best_f": self.best_f,
      }
    )

  def eval(self, x):
    """Yields the batch ``x`` for evaluation; returns its Evaluation and the paper's costs, the best recorded."""
    budget = self.config.budget
    if budget is not None and self.rollouts + x.shape[0] > budget:
      raise _OutOfBudget
    ev = yield x
    self.rollouts += x.shape[0]
    walled = objective.walled_cost(ev, self.config.cost)
    x_best, f_best = _argmin(x, walled)
    if f_best < self.best_f:
      self.best_x, self.best_f = x_best.astype(self.dtype), f_best
    return ev, walled

  def _record(self, stage, iteration, best, label=None):
    """A history row of ``stage``; the progress callback sees ``label`` (default: the stage)."""
    elapsed = time.perf_counter() - self.start
    self.history.append((stage, iteration, best, self.rollouts, elapsed))
    if self.progress is not None:
      self.progress(label or stage, iteration, best, self.rollouts, elapsed)

  def pso(self, key):
    """The restarts' swarms, ``parallel_swarms`` of them side by side; the best of all.

    Each generation is one batch of every particle of the swarms in flight;
    when a swarm stops, its slot takes the next restart.  Swarm r draws from
    its own key, ``fold_in(key, r)``, so its path does not depend on what runs
    beside it; each is a unit of the checkpoint.
    """
    c = self.config
    p = pso.DEFAULTS._replace(function_tolerance=c.function_tolerance)
    names = self._swarm_names()
    pending = [r for r in range(c.restarts) if names[r] not in self.finished]
    if c.search_loop == "device":
      return (yield from self._pso_on_device(key, pending, p))
    parallel = min(len(pending), parallel_swarms(c))

    slots = pending[:parallel]  # the restart each slot runs, None once it has no more to run
    queue = pending[parallel:]
    # Per slot: its swarm's start mark and its end, the best point by the paper's cost it has evaluated.
    started = []
    for r in slots:
      started.append((yield from self._swarm_start(key, r, p)))
    firsts, starts, ends = (list(a) for a in zip(*started, strict=True)) if slots else ([], [], [])
    if slots:
      swarm_keys, state = jax.tree.map(lambda *a: jnp.stack(a), *firsts)
    generation = -1  # generation 0: the initial swarms
    while any(r is not None for r in slots):
      swarm_keys, k = _split(swarm_keys)
      x, state = _ask(k, state, p)
      ev, walled = yield from self.eval(x.reshape(-1, x.shape[-1]))
      state = _tell(state, x, ev.cost.reshape(x.shape[:2]), p)
      generation += 1
      flags = np.asarray(_exit_flag(state, c.max_stall_iterations, p))
      points = np.asarray(x)
      for i, (r, w) in enumerate(zip(slots, walled.reshape(x.shape[:2]), strict=True)):
        if r is None:
          continue
        ends[i] = min(ends[i], _argmin(points[i], w), key=lambda xf: xf[1])
        if flags[i] == pso.RUNNING:
          continue
        self._swarm_done(r, int(flags[i]), int(state.iteration[i]), starts[i], ends[i])
        slots[i] = queue.pop(0) if queue else None
        if slots[i] is not None:
          first, starts[i], ends[i] = yield from self._swarm_start(key, slots[i], p)
          swarm_keys, state = jax.tree.map(lambda a, b, i=i: a.at[i].set(b), (swarm_keys, state), first)
      done = sum(n in self.finished for n in names)
      label = f"pso, {done}/{c.restarts} swarms done" if c.restarts > 1 else None
      self._record("pso", generation, self.best_f, label)
    return min((self.finished[n] for n in names), key=lambda xf: xf[1])

  def _swarm_done(self, r, flag, iterations, start, end):
    """Swarm r's stage, ended with exit flag ``flag`` after ``iterations``, and its unit's end (x, f)."""
    # Its own rollouts (its sample's and its generations'): the batch also held the swarms beside it.
    rollouts = _sample_size(self.config) + self.config.swarm_size * (iterations + 1)
    self._stage(self._swarm_names()[r], flag, _PSO_REASONS[flag], iterations, start, end[1], rollouts)
    self.finish(self._swarm_names()[r], end)

  def _swarm_names(self):
    c = self.config
    return [f"pso {r + 1}/{c.restarts}" if c.restarts > 1 else "pso" for r in range(c.restarts)]

  def _swarm_start(self, key, r, p):
    """Swarm r's (key, state), its start mark and its end so far (the sample's best)."""
    c = self.config
    # A third key only for the sample: a uniform swarm draws what it always drew (same seed, same run).
    keys = jax.random.split(jax.random.fold_in(key, r), 3 if c.initial_sample else 2)
    mark = self._mark(self._swarm_names()[r])
    initial, end = (yield from self._best_of_sample(keys[2], r)) if c.initial_sample else (None, (None, np.inf))
    init = pso.init(keys[1], self.problem.lower, self.problem.upper, c.swarm_size, c.max_iterations, p, initial)
    return (keys[0], init), mark, end

  def _pso_on_device(self, key, pending, p):
    """The restarts' swarms all at once, their generations looping on the device (``Config.search_loop``).

    The same swarms as the host's loop (each from its own key): the host sees
    them every ``DEVICE_CHUNK`` generations, for the progress, the budget and
    the best point; a swarm that has stopped rides along unchanged to the end
    of the loop (its rows are still evaluated: on a device a batch costs about
    the same whatever it holds).
    """
    c, names = self.config, self._swarm_names()
    started = []
    for r in pending:
      started.append((yield from self._swarm_start(key, r, p)))
    if started:
      firsts, starts, ends = (list(a) for a in zip(*started, strict=True))
      keys, state = jax.tree.map(lambda *a: jnp.stack(a), *firsts)
      end_x = jnp.stack(
        [state.x[i, 0] if x is None else jnp.asarray(x, state.x.dtype) for i, (x, _) in enumerate(ends)]
      )
      end_f = jnp.asarray([f for _, f in ends], state.best_f.dtype)
      flags = jnp.full(len(pending), pso.RUNNING)
      loop = _device_loop(self.problem.device_costs(), p, c.max_stall_iterations)
      rows, generation = len(pending) * c.swarm_size, -1
      while np.any(np.asarray(flags) == pso.RUNNING):
        n = DEVICE_CHUNK
        if c.budget is not None:
          n = min(n, (c.budget - self.rollouts) // rows)
          if n <= 0:
            raise _OutOfBudget
        keys, state, flags, end_x, end_f, done = loop(keys, state, flags, end_x, end_f, n)
        self.rollouts += int(done) * rows
        generation += int(done)
        i = int(np.argmin(np.asarray(end_f)))
        if float(end_f[i]) < self.best_f:
          self.best_x, self.best_f = np.asarray(end_x[i], self.dtype), float(end_f[i])
        for i, r in enumerate(pending):  # the swarms that stopped in this chunk end their units now
          if int(flags[i]) != pso.RUNNING and names[r] not in self.finished:
            end = (np.asarray(end_x[i]), float(end_f[i]))
            self._swarm_done(r, int(flags[i]), int(state.iteration[i]), starts[i], end)
        done_swarms = sum(n in self.finished for n in names)
        self._record(
          "pso", generation, self.best_f, f"pso, {done_swarms}/{c.restarts} swarms done" if c.restarts > 1 else None
        )
    return min((self.finished[n] for n in names), key=lambda xf: xf[1])

  def _best_of_sample(self, key, r):
    """Swarm r's initial swarm: the best ``swarm_size`` of ``initial_sample`` random timing vectors (t_on <= t_off)."""
    c = self.config
    n = _sample_size(c)
    x = timings_lib.from_pairs(jax.random.uniform(key, (n, 2, timings_lib.N_MTG), maxval=self.problem.duration))
    ev, walled = yield from self.eval(x)
    self._record("initial sample", r, self.best_f)
    return x[np.argsort(np.asarray(ev.cost), kind="stable")[: c.swarm_size]], _argmin(x, walled)

  def pattern_search(self, x, f, name="patternsearch"):
    c = self.config
    p = pattern_search.DEFAULTS._replace(initial_mesh_size=c.initial_mesh_size)
    start = self._mark(name)
    max_iterations, max_evaluations = pattern_search.default_limits(timings_lib.SIZE)
    state = pattern_search.init(x, f, self.problem.lower, self.problem.upper, p)
    while True:
      points = pattern_search.ask(state)
      # By the paper's cost, whatever the swarms' (Config.penalty): it polishes feasible points.
      _, walled = yield from self.eval(points)
      state = pattern_search.tell(state, points, walled, p, complete=c.complete_poll)
      self._record(name, int(state.iteration), self.best_f)
      flag = int(pattern_search.exit_flag(state, max_iterations, max_evaluations, p))
      if flag != pattern_search.RUNNING:
        break
    self._stage(name, flag, _PS_REASONS[flag], int(state.iteration), start, float(state.f))
    return np.asarray(state.x), float(state.f)

  def gradient(self, x0):
    c = self.config
    start = self._mark("gradient")
    tx = gradient.transformation(c.optimizer, c.gradient_iterations, gradient.Params(c.learning_rate))
    state = gradient.init(x0, self.problem.lower, self.problem.upper, tx)
    for _ in range(c.gradient_iterations):
      x = gradient.ask(state)
      _, _, g = self.problem.value_and_grad(x, c.width)
      _, walled = yield from self.eval(x)
      state = gradient.tell(state, g, walled, tx)
      self.gradients += x.shape[0]
      self._record("gradient", int(state.iteration), self.best_f)
    x, f = gradient.best(state)
    self._stage("gradient", 0, "max iterations", int(state.iteration), start, float(f))
    return np.asarray(x), float(f)

  def _mark(self, stage):
    """The start of ``stage``: (time, rollouts, gradients); it is the stage in progress until ``_stage`` ends it."""
    start = time.perf_counter(), self.rollouts, self.gradients
    self.open = stage, start
    return start

  def _stage(self, stage, flag, reason, iterations, start, best, rollouts=None):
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
