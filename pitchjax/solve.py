"""``optimize``: where the arm, the objective and the optimizers meet.

The paper's procedure (section III.B): MATLAB ``particleswarm`` over the 14
timings, then ``patternsearch`` from the swarm's best as a hybrid function,
kept only if it is better.  Here each PSO generation is one batched rollout of
the whole swarm and each pattern-search poll one batched rollout of its 2N
points (``pitchjax.objective.Problem``).

The gradient methods: ``"gradient"`` runs projected Adam (or L-BFGS) from K
random starts as one batch; ``"pso+gradient"`` refines the swarm's best with
it instead of pattern search, kept only if it is better.  They descend the
smoothed model's penalized cost (``objective.penalized_cost``) and rank their
iterates by the exact model's cost, one forward rollout each, so that every
method's result is judged by the same objective.
"""

import dataclasses
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from pitchjax import mtg, objective, paper, sim
from pitchjax import timings as timings_lib
from pitchjax.model import Model
from pitchjax.optim import gradient, pattern_search, pso

METHODS = ("pso", "patternsearch", "pso+patternsearch", "gradient", "pso+gradient")
PRESETS = ("matlab", "default")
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
    optimizer: the gradient methods' optax optimizer, ``"adam"`` or ``"lbfgs"``.
    starts: random starts of ``"gradient"`` (``"pso+gradient"`` starts from the swarm's best).
    gradient_iterations: steps of the gradient methods.
    learning_rate: their step, as a fraction of each timing's range.
    width: their activation edge width (s).
    cost: ``"neg_vx"`` or ``"inverse"``.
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
  optimizer: str = "adam"
  starts: int = 8
  gradient_iterations: int = 100
  learning_rate: float = gradient.DEFAULTS.learning_rate
  width: float = mtg.DEFAULT_WIDTH
  cost: str = "neg_vx"
  integrator: str = sim.DEFAULT_INTEGRATOR
  dt: float = sim.DEFAULT_DT
  duration: float = paper.DURATION

  def __post_init__(self):
    if self.method not in METHODS:
      raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
    if self.optimizer not in gradient.OPTIMIZERS:
      raise ValueError(f"optimizer must be one of {gradient.OPTIMIZERS}, got {self.optimizer!r}")
    for name in ("function_tolerance", "learning_rate", "width"):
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
    ):
      v, lo = getattr(self, name), minimum.get(name, 1)
      if not _is_int_at_least(v, lo):
        raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    if self.parallel_swarms is not None and not _is_int_at_least(self.parallel_swarms, 1):
      raise ValueError(f"parallel_swarms must be None or an integer >= 1, got {self.parallel_swarms!r}")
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


# The project's default, chosen by measurement (benchmarks/results/robustness_gpu.md,
# docs/optimizers.md): 256 swarms of 100, each started as the best of 5000
# random timings and stopped once its best moved less than 0.01 % in 20
# iterations, then pattern search from the best of them.  About 10.6M
# rollouts: since the torque limits are read at every evaluation (issue 18),
# the best basin known is found by about one swarm in 90, so a run needs many
# swarms to find it reliably; 64 of them, or a looser stall test, hit in 5 to 8
# runs of 10.  On a GPU they run side by side.
DEFAULT = {"initial_sample": 5000, "restarts": 256, "function_tolerance": 1e-4}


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


Progress = Callable[[str, int, float, int, float], None]


def optimize(model: Model, config: Config | None = None, progress: Progress | None = None, **overrides) -> Result:
  """Optimizes the 14 MTG timings for the ball's velocity toward the batter.

  Args:
    model: the arm.
    config: a ``Config`` (default: ``preset("default")``); keyword arguments
      override its fields (``optimize(model, method="pso", seed=3)``).
    progress: called after every iteration with (stage, iteration, best cost,
      rollouts so far, seconds so far); with restarts, the PSO's stage reads
      ``"pso, 3/64 swarms done"``.

  Returns:
    The result.

  Raises:
    ValueError: a bad configuration.
  """
  config = dataclasses.replace(config or preset("default"), **overrides)
  problem = objective.Problem(
    model, duration=config.duration, dt=config.dt, integrator=config.integrator, cost=config.cost
  )
  run = _Run(problem, config, progress)
  key = jax.random.key(config.seed)
  x = f = None
  if config.method.startswith("pso"):
    x, f = run.pso(key)
  if config.method == "patternsearch":  # MATLAB's patternsearch needs an x0: the middle of the box
    x = 0.5 * (problem.lower + problem.upper)
    f = float(run.eval(x[None]).cost[0])
  if config.method == "gradient":
    u = jax.random.uniform(key, (config.starts, problem.lower.size))
    x, f = run.gradient(problem.lower + u * (problem.upper - problem.lower))
  elif config.method.endswith("gradient"):
    x, f = _better(run.gradient(x[None]), (x, f))
  elif config.method.endswith("patternsearch"):
    x, f = _better(run.pattern_search(x, f), (x, f))
  # The optimum with its trajectory: a program of its own (the search's leaves
  # the trajectory out, objective._evaluator says why), compiled for a batch of one.
  evaluation, trajectory = jax.tree.map(lambda a: np.asarray(a)[0], problem.rollout(np.asarray(x)[None]))
  return Result(
    timings=timings_lib.split(np.asarray(x)),
    evaluation=evaluation,
    trajectory=trajectory,
    history=run.history,
    stages=run.stages,
    n_rollouts=run.rollouts,
    n_gradients=run.gradients,
    wall_time=time.perf_counter() - run.start,
    config=config,
    dynamics=model.dynamics,
  )


def _parallel_swarms(config):
  """``config.parallel_swarms``, or by default all restarts on an accelerator and one on a CPU.

  A GPU runs a batch of thousands in about the time of a hundred; a CPU runs
  no more rollouts per second in a larger batch (benchmarks/results/throughput.md).
  """
  if config.parallel_swarms is not None:
    return config.parallel_swarms
  return 1 if jax.default_backend() == "cpu" else config.restarts


@jax.jit
def _split(keys):
  """Each swarm's key, split: (the key it keeps, the key of this generation)."""
  pairs = jax.vmap(jax.random.split)(keys)
  return pairs[:, 0], pairs[:, 1]


# pso's functions over a stack of swarms, one per slot.
_ask = jax.jit(jax.vmap(pso.ask, in_axes=(0, 0, None)))
_tell = jax.jit(jax.vmap(pso.tell, in_axes=(0, 0, 0, None)))
_exit_flag = jax.jit(jax.vmap(pso.exit_flag, in_axes=(0, None, None)))


def _better(refined, start):
  """The refined (x, f) if its f is lower than the start's, else the start: a hybrid keeps only an improvement."""
  return refined if refined[1] < start[1] else start


class _Run:
  """The bookkeeping shared by the stages: rollouts, history, progress."""

  def __init__(self, problem, config, progress):
    self.problem, self.config, self.progress = problem, config, progress
    self.rollouts, self.gradients, self.history, self.stages = 0, 0, [], []
    self.start = time.perf_counter()

  def eval(self, x):
    self.rollouts += x.shape[0]
    return self.problem.eval(x)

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
    beside it.
    """
    c = self.config
    p = pso.DEFAULTS._replace(function_tolerance=c.function_tolerance)
    # A third key only for the sample: a uniform swarm draws what it always drew (same seed, same run).
    keys = [jax.random.split(jax.random.fold_in(key, r), 3 if c.initial_sample else 2) for r in range(c.restarts)]
    parallel = min(c.restarts, _parallel_swarms(c))
    initial = self._best_of_samples([k[2] for k in keys], parallel) if c.initial_sample else [None] * c.restarts
    names = [f"pso {r + 1}/{c.restarts}" if c.restarts > 1 else "pso" for r in range(c.restarts)]

    def start(r):
      init = pso.init(keys[r][1], self.problem.lower, self.problem.upper, c.swarm_size, c.max_iterations, p, initial[r])
      return keys[r][0], init

    slots = list(range(parallel))  # the restart each slot runs, None once it has no more to run
    key, state = jax.tree.map(lambda *a: jnp.stack(a), *map(start, slots))
    starts = [self._mark() for _ in slots]
    best_x, best_f, generation, done = None, np.inf, -1, 0  # generation 0: the initial swarms
    while any(r is not None for r in slots):
      key, k = _split(key)
      x, state = _ask(k, state, p)
      state = _tell(state, x, self.eval(x.reshape(-1, x.shape[-1])).cost.reshape(x.shape[:2]), p)
      generation += 1
      flags = np.asarray(_exit_flag(state, c.max_stall_iterations, p))
      for i, r in enumerate(slots):
        if r is None or flags[i] == pso.RUNNING:
          continue
        f, iterations = float(state.best_f[i]), int(state.iteration[i])
        # Its own rollouts: the batch also held the swarms beside it.
        self._stage(
          names[r], int(flags[i]), _PSO_REASONS[flags[i]], iterations, starts[i], f, c.swarm_size * (iterations + 1)
        )
        done += 1
        if f < best_f:
          best_x, best_f = np.asarray(state.best_x[i]), f
        slots[i] = r + parallel if r + parallel < c.restarts else None
        if slots[i] is not None:
          key, state = jax.tree.map(lambda a, b, i=i: a.at[i].set(b), (key, state), start(slots[i]))
          starts[i] = self._mark()
      label = f"pso, {done}/{c.restarts} swarms done" if c.restarts > 1 else None
      self._record("pso", generation, min(best_f, float(jnp.min(state.best_f))), label)
    return best_x, best_f

  def _best_of_samples(self, keys, parallel):
    """Per key, the best ``swarm_size`` of ``initial_sample`` random timing vectors; batches of ``parallel`` swarms."""
    c, n_mtg = self.config, timings_lib.N_MTG
    start = self._mark()
    n = -(-c.initial_sample // c.swarm_size) * c.swarm_size
    t = jnp.concatenate([jax.random.uniform(k, (n, 2, n_mtg), maxval=self.problem.duration) for k in keys])
    x = timings_lib.from_pairs(t)
    f = np.full(x.shape[0], np.inf)
    batch = parallel * c.swarm_size
    for i in range(0, x.shape[0], batch):
      f[i : i + batch] = self.eval(x[i : i + batch]).cost
      self._record("initial sample", i // batch, float(f.min()))
    self._stage("initial sample", 0, "sampled", -(-x.shape[0] // batch), start, float(f.min()))
    best = np.argsort(f.reshape(len(keys), n), axis=1, kind="stable")[:, : c.swarm_size]
    return [xs[b] for xs, b in zip(x.reshape(len(keys), n, -1), best, strict=True)]

  def pattern_search(self, x, f):
    c, p = self.config, pattern_search.DEFAULTS
    start = self._mark()
    max_iterations, max_evaluations = pattern_search.default_limits(timings_lib.SIZE)
    state = pattern_search.init(x, f, self.problem.lower, self.problem.upper, p)
    while True:
      points = pattern_search.ask(state)
      state = pattern_search.tell(state, points, self.eval(points).cost, p, complete=c.complete_poll)
      self._record("patternsearch", int(state.iteration), float(state.f))
      flag = int(pattern_search.exit_flag(state, max_iterations, max_evaluations, p))
      if flag != pattern_search.RUNNING:
        break
    self._stage("patternsearch", flag, _PS_REASONS[flag], int(state.iteration), start, float(state.f))
    return np.asarray(state.x), float(state.f)

  def gradient(self, x0):
    c = self.config
    start = self._mark()
    tx = gradient.transformation(c.optimizer, c.gradient_iterations, gradient.Params(c.learning_rate))
    state = gradient.init(x0, self.problem.lower, self.problem.upper, tx)
    for _ in range(c.gradient_iterations):
      x = gradient.ask(state)
      _, _, g = self.problem.value_and_grad(x, c.width)
      state = gradient.tell(state, g, self.eval(x).cost, tx)
      self.gradients += x.shape[0]
      self._record("gradient", int(state.iteration), float(state.best_f.min()))
    x, f = gradient.best(state)
    self._stage("gradient", 0, "max iterations", int(state.iteration), start, float(f))
    return np.asarray(x), float(f)

  def _mark(self):
    return time.perf_counter(), self.rollouts, self.gradients

  def _stage(self, stage, flag, reason, iterations, start, best, rollouts=None):
    t0, r0, g0 = start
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
