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
    restarts: independent swarms run one after another (new keys); the best is kept.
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
    for name in ("swarm_size", "max_iterations", "max_stall_iterations", "restarts", "starts", "gradient_iterations"):
      v = getattr(self, name)
      if not isinstance(v, int) or isinstance(v, bool) or v < (2 if name == "swarm_size" else 1):
        raise ValueError(f"{name} must be an integer >= {2 if name == 'swarm_size' else 1}, got {v!r}")
    s = self.initial_sample
    if not isinstance(s, int) or isinstance(s, bool) or s < 0:
      raise ValueError(f"initial_sample must be an integer >= 0, got {s!r}")
    if not isinstance(self.seed, int) or self.seed < 0:
      raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
    sim.steps(self.duration, self.dt)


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
# docs/model.md): eight swarms of 100, each started as the best of 5000 random
# timings and stopped once its best moved less than 0.1 % in 20 iterations,
# then pattern search from the best of them.  About 150k rollouts, four times
# MATLAB's, for a run that lands far more often near the best optimum known.
DEFAULT = {"initial_sample": 5000, "restarts": 8, "function_tolerance": 1e-3}


@dataclasses.dataclass
class Result:
  """An optimization run.

  Attributes:
    timings: the best timings found.
    evaluation: the objective there (cost, ball velocity, each constraint's violation).
    trajectory: the simulation there (``pitchjax.simulate`` of ``timings``), as NumPy arrays.
    history: one row per iteration of each stage: (stage, iteration, best cost, rollouts so far, wall s).
    stages: per stage: method, exit flag, reason, iterations, rollouts, best cost, wall time.
    n_rollouts: forward rollouts in all.
    n_gradients: gradient evaluations in all (one per start and step of a gradient method).
    wall_time: seconds in all, compilation included.
    config: the configuration.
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


Progress = Callable[[str, int, float, int, float], None]


def optimize(model: Model, config: Config | None = None, progress: Progress | None = None, **overrides) -> Result:
  """Optimizes the 14 MTG timings for the ball's velocity toward the batter.

  Args:
    model: the arm.
    config: a ``Config`` (default: ``preset("default")``); keyword arguments
      override its fields (``optimize(model, method="pso", seed=3)``).
    progress: called after every iteration with (stage, iteration, best cost,
      rollouts so far, seconds so far).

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
    for r in range(config.restarts):
      xr, fr = run.pso(jax.random.fold_in(key, r), f"pso {r + 1}/{config.restarts}" if config.restarts > 1 else "pso")
      if f is None or fr < f:
        x, f = xr, fr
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
  # The optimum, rolled out in a batch of the last stage's size: a program
  # already compiled, where a batch of one would compile another.
  batch = problem.rollout(np.repeat(np.asarray(x)[None], run.batch, axis=0))
  evaluation, trajectory = jax.tree.map(lambda a: np.asarray(a)[0], batch)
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
  )


def _better(refined, start):
  """The refined (x, f) if its f is lower than the start's, else the start: a hybrid keeps only an improvement."""
  return refined if refined[1] < start[1] else start


class _Run:
  """The bookkeeping shared by the stages: rollouts, history, progress."""

  def __init__(self, problem, config, progress):
    self.problem, self.config, self.progress = problem, config, progress
    self.rollouts, self.gradients, self.history, self.stages = 0, 0, [], []
    self.batch = None  # the size of the last batch evaluated
    self.start = time.perf_counter()

  def eval(self, x):
    self.rollouts += x.shape[0]
    self.batch = x.shape[0]
    return self.problem.eval(x)

  def _record(self, stage, iteration, best):
    elapsed = time.perf_counter() - self.start
    self.history.append((stage, iteration, best, self.rollouts, elapsed))
    if self.progress is not None:
      self.progress(stage, iteration, best, self.rollouts, elapsed)

  def pso(self, key, stage):
    c = self.config
    p = pso.DEFAULTS._replace(function_tolerance=c.function_tolerance)
    start = self._mark()
    # A third key only for the sample: a uniform swarm draws what it always drew (same seed, same run).
    key, k, *k_sample = jax.random.split(key, 3 if c.initial_sample else 2)
    initial = self._best_of_sample(k_sample[0], f"{stage} initial sample") if c.initial_sample else None
    state = pso.init(k, self.problem.lower, self.problem.upper, c.swarm_size, c.max_iterations, p, initial)
    while True:
      key, k = jax.random.split(key)
      x, state = pso.ask(k, state, p)
      state = pso.tell(state, x, self.eval(x).cost, p)
      self._record(stage, int(state.iteration), float(state.best_f))
      flag = int(pso.exit_flag(state, c.max_stall_iterations, p))
      if flag != pso.RUNNING:
        break
    self._stage(stage, flag, _PSO_REASONS[flag], int(state.iteration), start, float(state.best_f))
    return np.asarray(state.best_x), float(state.best_f)

  def _best_of_sample(self, key, stage):
    """The best ``swarm_size`` of ``initial_sample`` random timing vectors, evaluated a swarm at a time."""
    c, n_mtg = self.config, timings_lib.N_MTG
    n = -(-c.initial_sample // c.swarm_size) * c.swarm_size
    t = jax.random.uniform(key, (n, 2, n_mtg), maxval=self.problem.duration)
    x = np.asarray(jnp.sort(t, axis=1).reshape(n, 2 * n_mtg))  # t_on <= t_off: the sorted pair of each MTG
    f = np.full(n, np.inf)
    for i in range(0, n, c.swarm_size):
      f[i : i + c.swarm_size] = self.eval(x[i : i + c.swarm_size]).cost
      self._record(stage, i // c.swarm_size, float(f.min()))
    return x[np.argsort(f, kind="stable")[: c.swarm_size]]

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

  def _stage(self, stage, flag, reason, iterations, start, best):
    t0, r0, g0 = start
    self.stages.append(
      {
        "method": stage,
        "exit_flag": flag,
        "reason": reason,
        "iterations": iterations,
        "rollouts": self.rollouts - r0,
        "gradients": self.gradients - g0,
        "best_cost": best,
        "wall_time": time.perf_counter() - t0,
      }
    )
