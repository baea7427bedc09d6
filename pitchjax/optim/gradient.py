"""Projected gradient descent over timing vectors: an optax chain, K starts at once.

The optimizer's variable ``u`` lives in the unit box; the timings it stands for
are ``lower + (upper - lower) * order(u)``, where ``order`` sorts each
(t_on, t_off) pair: the earlier of the two is the onset.  Every point of the box
is then a valid timing vector, so ``t_on <= t_off`` needs no constraint, and
the box is kept by ``optax.projections.projection_box`` after every update.
(Projecting onto ``t_on <= t_off`` instead would couple a pair's coordinates,
and with Adam's per-coordinate scaling the projected step can vanish anywhere
on ``t_on == t_off``, short of the constrained minimum.)  An MTG left off is a
pair that meets; the objective is continuous across the swap.

A learning rate is a fraction of each variable's range.  ``"adam"`` (the
default) is ``optax.adam`` with the rate decayed along a cosine to 1 % of it
over the run, so that the iterate settles on the active constraints instead of
stepping across them; ``"lbfgs"`` is ``optax.lbfgs`` with a fixed step and no
line search (so that one iteration costs one gradient evaluation), projected
the same way: a heuristic, since L-BFGS's curvature pairs then include the
projection.

K starts are a leading axis on every array; the optax state is ``vmap``-ed
over it so that L-BFGS's inner products do not mix starts.  As for PSO and
pattern search, the objective is the caller's: ``ask`` gives the points,
``tell`` takes their gradients and the scores that rank them.
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

OPTIMIZERS = ("adam", "lbfgs")


class Params(NamedTuple):
  """Attributes:
  learning_rate: step, as a fraction of each variable's range.
  """

  learning_rate: float = 0.02


DEFAULTS = Params()


def transformation(name: str, steps: int, params: Params = DEFAULTS) -> optax.GradientTransformation:
  """The optax transformation ``name`` (``OPTIMIZERS``) for a run of ``steps`` steps at ``params.learning_rate``."""
  if name == "adam":
    return optax.adam(optax.cosine_decay_schedule(params.learning_rate, steps, alpha=0.01))
  if name == "lbfgs":
    return optax.lbfgs(params.learning_rate, linesearch=None)
  raise ValueError(f"optimizer must be one of {OPTIMIZERS}, got {name!r}")


class State(NamedTuple):
  """Attributes:
  u: (K, D) current iterates in the unit box (pairs in either order).
  opt_state: the optax state, with K in front.
  best_u: (K, D) the best point of each start so far.
  best_f: (K,) its value.
  iteration: () iterations told.
  lower: (D,) lower bounds.
  upper: (D,) upper bounds.
  """

  u: jax.Array
  opt_state: optax.OptState
  best_u: jax.Array
  best_f: jax.Array
  iteration: jax.Array
  lower: jax.Array
  upper: jax.Array


def order(u):
  """Sorts each pair of (..., 2 P) points, first halves onsets: ``(min, max)`` of each pair."""
  n = u.shape[-1] // 2
  on, off = u[..., :n], u[..., n:]
  return jnp.concatenate([jnp.minimum(on, off), jnp.maximum(on, off)], axis=-1)


def init(x0, lower, upper, tx: optax.GradientTransformation) -> State:
  """Starts from (K, D) points (clipped into the box; a pair out of order is read sorted)."""
  lower, upper = jnp.asarray(lower), jnp.asarray(upper)
  x0 = jnp.asarray(x0, lower.dtype)
  u = order(optax.projections.projection_box((x0 - lower) / (upper - lower), 0.0, 1.0))
  return State(u, jax.vmap(tx.init)(u), u, jnp.full(u.shape[0], jnp.inf, u.dtype), jnp.array(0), lower, upper)


def ask(state: State) -> jax.Array:
  """The (K, D) points to evaluate, in the caller's units, each pair ordered."""
  return _to_x(state, state.u)


def _to_x(state, u):
  return state.lower + order(u) * (state.upper - state.lower)


@functools.partial(jax.jit, static_argnums=3)
def tell(state: State, grad, score, tx: optax.GradientTransformation) -> State:
  """One projected step from the told points.

  Args:
    state: the state whose ``ask`` was evaluated.
    grad: (K, D) the gradient of the cost descended, in the caller's units.
    score: (K,) the value that ranks the told points for ``best_u`` (may be
      another cost than the one differentiated, e.g. the exact model's;
      non-finite counts as worst).
    tx: the optax transformation ``init`` was given.

  Returns:
    The state after the step.
  """
  _, pullback = jax.vjp(lambda u: _to_x(state, u), state.u)
  (g,) = pullback(jnp.nan_to_num(grad))
  updates, opt_state = jax.vmap(tx.update)(g, state.opt_state, state.u)
  u = optax.projections.projection_box(state.u + updates, 0.0, 1.0)
  score = jnp.where(jnp.isfinite(score), score, jnp.inf)
  better = score < state.best_f
  best_u = jnp.where(better[:, None], state.u, state.best_u)
  return State(u, opt_state, best_u, jnp.minimum(score, state.best_f), state.iteration + 1, state.lower, state.upper)


def best(state: State) -> tuple[jax.Array, jax.Array]:
  """The best point over all starts (D,), in the caller's units, and its score."""
  k = jnp.argmin(state.best_f)
  return _to_x(state, state.best_u[k]), state.best_f[k]
