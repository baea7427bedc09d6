"""Generalized pattern search with the semantics and defaults of MATLAB's ``patternsearch``.

As documented (shared/REFERENCE.md): poll directions ``GPSPositiveBasis2N``
(+e1..+eN, then -e1..-eN), initial mesh size 1, the mesh doubled after a
successful poll and halved after an unsuccessful one, each variable's step
scaled by a power of two near its range (``ScaleMesh``: ``2^round(log2(ub - lb))``,
0.0625 for bounds [0, 0.06]), poll points projected into the bounds, and the
stopping tests on mesh size, iterations and evaluations.

All 2N poll points are asked for at once, so an objective evaluates them as one
batch; ``tell`` then moves to the point MATLAB's opportunistic poll would have
taken (the first improving one in poll order), or with ``complete=True`` to
the best of them.  The iterates are MATLAB's; the evaluation count is 2N per
poll, since the batch costs about the time of one.
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

# Exit flags.
RUNNING, MAX_ITERATIONS, MESH_TOLERANCE, MAX_EVALUATIONS = -1, 0, 1, -2


class Params(NamedTuple):
  """Pattern search coefficients; the defaults are MATLAB's ``patternsearch`` options."""

  initial_mesh_size: float = 1.0
  expansion: float = 2.0
  contraction: float = 0.5
  mesh_tolerance: float = 1e-6


DEFAULTS = Params()


class State(NamedTuple):
  """Attributes:
  x: (D,) current point.
  f: () its value.
  mesh: () mesh size.
  scale: (D,) per-variable scale of the mesh.
  iteration: () polls told.
  evaluations: () objective evaluations so far (the start point's included).
  lower: (D,) lower bounds.
  upper: (D,) upper bounds.
  """

  x: jax.Array
  f: jax.Array
  mesh: jax.Array
  scale: jax.Array
  iteration: jax.Array
  evaluations: jax.Array
  lower: jax.Array
  upper: jax.Array


def init(x0, f0, lower, upper, params: Params = DEFAULTS) -> State:
  """Starts from ``x0`` (D,), whose value ``f0`` is already known (one evaluation)."""
  lower, upper = jnp.asarray(lower), jnp.asarray(upper)
  x0 = jnp.clip(jnp.asarray(x0, lower.dtype), lower, upper)
  scale = 2.0 ** jnp.round(jnp.log2(upper - lower))
  return State(
    x=x0,
    f=jnp.asarray(f0, lower.dtype),
    mesh=jnp.asarray(params.initial_mesh_size, lower.dtype),
    scale=scale.astype(lower.dtype),
    iteration=jnp.asarray(0, jnp.int32),
    evaluations=jnp.asarray(1, jnp.int32),
    lower=lower,
    upper=upper,
  )


@jax.jit
def ask(state: State):
  """The 2N poll points (2N, D): +e1..+eN then -e1..-eN, scaled, projected into the bounds."""
  d = state.x.shape[0]
  directions = jnp.concatenate([jnp.eye(d), -jnp.eye(d)])
  return jnp.clip(state.x + state.mesh * state.scale * directions, state.lower, state.upper)


@functools.partial(jax.jit, static_argnames="complete")
def tell(state: State, points, fitness, params: Params = DEFAULTS, complete: bool = False) -> State:
  """Takes the values (2N,) of the poll points; moves on success, then resizes the mesh.

  Opportunistic (MATLAB's default): the first improving point in poll order.
  ``complete``: the best point, if it improves.
  """
  improving = fitness < state.f
  i = jnp.argmin(fitness) if complete else jnp.argmax(improving)  # argmax: first True
  success = improving[i]
  return state._replace(
    x=jnp.where(success, points[i], state.x),
    f=jnp.where(success, fitness[i], state.f),
    mesh=state.mesh * jnp.where(success, params.expansion, params.contraction),
    iteration=state.iteration + 1,
    evaluations=state.evaluations + points.shape[0],
  )


def exit_flag(state: State, max_iterations: int, max_evaluations: int, params: Params = DEFAULTS) -> jax.Array:
  """``RUNNING``, ``MESH_TOLERANCE`` (1), ``MAX_ITERATIONS`` (0) or ``MAX_EVALUATIONS`` (-2)."""
  return jnp.where(
    state.mesh < params.mesh_tolerance,
    MESH_TOLERANCE,
    jnp.where(
      state.iteration >= max_iterations,
      MAX_ITERATIONS,
      jnp.where(state.evaluations >= max_evaluations, MAX_EVALUATIONS, RUNNING),
    ),
  )


def default_limits(dim: int) -> tuple[int, int]:
  """MATLAB's ``MaxIterations`` (100 nvars) and ``MaxFunctionEvaluations`` (2000 nvars)."""
  return 100 * dim, 2000 * dim
