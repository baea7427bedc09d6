"""Particle swarm optimization with the semantics and defaults of MATLAB's ``particleswarm``.

As documented for the Global Optimization Toolbox (shared/REFERENCE.md):
random neighbourhoods that grow while the best value stalls and reset when it
improves, an adaptive inertia (doubled while improving, halved after long
stalls, clamped to ``InertiaRange``), positions clipped to the bounds with the
velocity of a clipped coordinate zeroed, and the stall test on the relative
change of the best value over ``MaxStallIterations`` iterations.

Pure functions over a state pytree, as in evosax: ``init``, ``ask``, ``tell``,
``done``.  The whole swarm is asked for and told at once, so an objective can
evaluate it as one batch.  Swarm size, dimension and the iteration limits fix
array shapes and are static; the coefficients live in ``Params``.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

# Exit flags, as MATLAB's.
RUNNING, MAX_ITERATIONS, STALLED = -1, 0, 1


class Params(NamedTuple):
  """PSO coefficients; the defaults are MATLAB's ``particleswarm`` options."""

  inertia_range: tuple = (0.1, 1.1)
  self_weight: float = 1.49
  social_weight: float = 1.49
  min_neighbors_fraction: float = 0.25
  function_tolerance: float = 1e-6
  initial_swarm_span: float = 2000.0


DEFAULTS = Params()


class State(NamedTuple):
  """The swarm.

  Attributes:
    x: (S, D) positions.
    v: (S, D) velocities.
    p: (S, D) personal best positions.
    pf: (S,) personal best values.
    best_x: (D,) best position found.
    best_f: () its value.
    inertia: () current inertia W.
    neighbors: () neighbourhood size N.
    stall: () stall counter c.
    iteration: () iterations told so far, the initial swarm being iteration 0.
    history: (max_iterations + 1,) best value after each iteration (inf after the last).
    lower: (D,) lower bounds.
    upper: (D,) upper bounds.
  """

  x: jax.Array
  v: jax.Array
  p: jax.Array
  pf: jax.Array
  best_x: jax.Array
  best_f: jax.Array
  inertia: jax.Array
  neighbors: jax.Array
  stall: jax.Array
  iteration: jax.Array
  history: jax.Array
  lower: jax.Array
  upper: jax.Array


def default_swarm_size(dim: int) -> int:
  """MATLAB's ``SwarmSize`` default, ``min(100, 10 nvars)``."""
  return min(100, 10 * dim)


def default_max_iterations(dim: int) -> int:
  """MATLAB's ``MaxIterations`` default, ``200 nvars``."""
  return 200 * dim


def _min_neighbors(swarm_size, params):
  return jnp.maximum(2, jnp.floor(swarm_size * params.min_neighbors_fraction)).astype(jnp.int32)


def init(
  key, lower, upper, swarm_size: int, max_iterations: int, params: Params = DEFAULTS, initial_swarm=None
) -> State:
  """A swarm uniform in the bounds, velocities uniform in ``[-r, r]``, ``r = min(ub - lb, span)``.

  Args:
    key: a PRNG key.
    lower: (D,) lower bounds.
    upper: (D,) upper bounds.
    swarm_size: number of particles S (static).
    max_iterations: iteration limit (static; sizes the history).
    params: coefficients.
    initial_swarm: MATLAB's ``InitialSwarmMatrix``, (K, D) with K <= S: the
      first K particles, clipped to the bounds; the other S - K are uniform.

  Returns:
    The state; ``ask`` then returns the initial positions to evaluate.
  """
  lower, upper = jnp.asarray(lower), jnp.asarray(upper)
  if lower.shape != upper.shape or lower.ndim != 1 or not bool(jnp.all(upper > lower)):
    raise ValueError("bounds must be 1-D arrays of one shape with upper > lower")
  if swarm_size < 2 or max_iterations < 1:
    raise ValueError(f"need swarm_size >= 2 and max_iterations >= 1, got {swarm_size} and {max_iterations}")
  kx, kv = jax.random.split(key)
  dim = lower.shape[0]
  x = jax.random.uniform(kx, (swarm_size, dim), lower.dtype, lower, upper)
  if initial_swarm is not None:
    given = jnp.asarray(initial_swarm, lower.dtype)
    if given.ndim != 2 or given.shape[1] != dim or given.shape[0] > swarm_size:
      raise ValueError(f"initial_swarm must be (K, {dim}) with K <= swarm_size = {swarm_size}, got {given.shape}")
    x = x.at[: given.shape[0]].set(jnp.clip(given, lower, upper))
  r = jnp.minimum(upper - lower, params.initial_swarm_span)
  v = jax.random.uniform(kv, (swarm_size, dim), lower.dtype, -r, r)
  inf = jnp.asarray(jnp.inf, lower.dtype)
  return State(
    x=x,
    v=v,
    p=x,
    pf=jnp.full(swarm_size, inf),
    best_x=x[0],
    best_f=inf,
    inertia=jnp.asarray(jnp.max(jnp.asarray(params.inertia_range)), lower.dtype),
    neighbors=_min_neighbors(swarm_size, params),
    stall=jnp.asarray(0, jnp.int32),
    iteration=jnp.asarray(-1, jnp.int32),
    history=jnp.full(max_iterations + 1, inf),
    lower=lower,
    upper=upper,
  )


@jax.jit
def ask(key, state: State, params: Params = DEFAULTS):
  """The positions to evaluate next: the initial swarm first, then one PSO move.

  Returns:
    ``(x, state)``: (S, D) candidates and the state holding them and their velocities.
  """
  s, d = state.x.shape
  k_nb, k1, k2 = jax.random.split(key, 3)
  # A fresh random neighbourhood of N particles for each particle, itself included.
  scores = jax.random.uniform(k_nb, (s, s)).at[jnp.arange(s), jnp.arange(s)].set(-1.0)
  rank = jnp.argsort(jnp.argsort(scores, axis=1), axis=1)
  in_nb = rank < state.neighbors
  g = state.p[jnp.argmin(jnp.where(in_nb, state.pf[None, :], jnp.inf), axis=1)]
  u1 = jax.random.uniform(k1, (s, d), state.x.dtype)
  u2 = jax.random.uniform(k2, (s, d), state.x.dtype)
  v = (
    state.inertia * state.v + params.self_weight * u1 * (state.p - state.x) + params.social_weight * u2 * (g - state.x)
  )
  v = jnp.where(jnp.isfinite(v), v, state.v)
  x = state.x + v
  clipped = (x < state.lower) | (x > state.upper)
  x = jnp.clip(x, state.lower, state.upper)
  v = jnp.where(clipped, 0.0, v)
  first = state.iteration < 0
  x = jnp.where(first, state.x, x)
  v = jnp.where(first, state.v, v)
  return x, state._replace(x=x, v=v)


@jax.jit
def tell(state: State, x, fitness, params: Params = DEFAULTS) -> State:
  """Takes the values (S,) of the positions (S, D) that ``ask`` returned.

  Updates the personal bests (on strict improvement), the best point, and,
  after the initial swarm, the stall counter, the neighbourhood size and the
  inertia (MATLAB's rules 4 and 5).
  """
  s = x.shape[0]
  better = fitness < state.pf
  p = jnp.where(better[:, None], x, state.p)
  pf = jnp.where(better, fitness, state.pf)
  i = jnp.argmin(pf)
  improved = pf[i] < state.best_f
  best_x = jnp.where(improved, p[i], state.best_x)
  best_f = jnp.where(improved, pf[i], state.best_f)
  min_nb = _min_neighbors(s, params)
  adapt = state.iteration >= 0
  stall = jnp.where(improved, jnp.maximum(0, state.stall - 1), state.stall + 1)
  neighbors = jnp.where(improved, min_nb, jnp.minimum(state.neighbors + min_nb, s))
  bounds = jnp.asarray(params.inertia_range)
  inertia = jnp.where(stall < 2, 2 * state.inertia, jnp.where(stall > 5, state.inertia / 2, state.inertia))
  inertia = jnp.clip(inertia, jnp.min(bounds), jnp.max(bounds))
  iteration = state.iteration + 1
  return state._replace(
    p=p,
    pf=pf,
    best_x=best_x,
    best_f=best_f,
    stall=jnp.where(adapt, stall, state.stall),
    neighbors=jnp.where(adapt, neighbors, state.neighbors),
    inertia=jnp.where(adapt, inertia, state.inertia),
    iteration=iteration,
    history=state.history.at[iteration].set(best_f),
  )


def exit_flag(state: State, max_stall_iterations: int = 20, params: Params = DEFAULTS) -> jax.Array:
  """``RUNNING``, ``MAX_ITERATIONS`` (0) or ``STALLED`` (1), as MATLAB's exit flags."""
  k = state.iteration
  max_iterations = state.history.shape[0] - 1
  f_now = state.history[jnp.clip(k, 0, max_iterations)]
  f_then = state.history[jnp.clip(k - max_stall_iterations, 0, max_iterations)]
  change = jnp.abs(f_then - f_now) / jnp.maximum(1.0, jnp.abs(f_now))
  stalled = (k > max_stall_iterations) & (change <= params.function_tolerance)
  return jnp.where(stalled, STALLED, jnp.where(k >= max_iterations, MAX_ITERATIONS, RUNNING))


def done(state: State, max_stall_iterations: int = 20, params: Params = DEFAULTS) -> jax.Array:
  """Whether the swarm has stopped (``exit_flag != RUNNING``)."""
  return exit_flag(state, max_stall_iterations, params) != RUNNING
