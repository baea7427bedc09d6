"""PSO, pattern search, the augmented Lagrangian: each MATLAB rule pinned, known minima of analytic functions found."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pitchjax.optim import gradient, pattern_search, pso

D = 14
LOWER, UPPER = -5.0 * np.ones(D), 5.0 * np.ones(D)


def sphere(x):
  return jnp.sum((x - 1.0) ** 2, axis=-1)


def rosenbrock(x):
  return jnp.sum(100 * (x[..., 1:] - x[..., :-1] ** 2) ** 2 + (1 - x[..., :-1]) ** 2, axis=-1)


def rastrigin(x):
  return 10 * D + jnp.sum(x**2 - 10 * jnp.cos(2 * jnp.pi * x), axis=-1)


def _run_pso(f, seed, swarm_size=100, max_iterations=1000):
  key = jax.random.key(seed)
  key, k = jax.random.split(key)
  state = pso.init(k, LOWER, UPPER, swarm_size, max_iterations)
  while not pso.done(state):
    key, k = jax.random.split(key)
    x, state = pso.ask(k, state)
    state = pso.tell(state, x, f(x))
  return state


def _run_ps(f, x0, complete=False):
  state = pattern_search.init(x0, f(jnp.asarray(x0)), LOWER, UPPER)
  max_it, max_ev = pattern_search.default_limits(D)
  while int(pattern_search.exit_flag(state, max_it, max_ev)) == pattern_search.RUNNING:
    points = pattern_search.ask(state)
    state = pattern_search.tell(state, points, f(points), complete=complete)
  return state


# Tolerances: a stalled swarm (relative change < 1e-6 over 20 iterations)
# sits within about 1e-3 of a smooth minimum; Rastrigin's nearest local minima
# are 1 apart in value, so "the global one" is below 0.5.
def test_pso_sphere():
  state = _run_pso(sphere, 0)
  assert float(state.best_f) < 1e-4
  np.testing.assert_allclose(state.best_x, 1.0, atol=1e-2)
  assert int(pso.exit_flag(state)) == pso.STALLED


def test_pso_rastrigin_global_basin():
  state = _run_pso(rastrigin, 0, swarm_size=400)
  assert float(state.best_f) < 20.0  # 14-D Rastrigin: PSO reaches a low basin ...
  assert float(state.best_f) < float(rastrigin(jnp.asarray(state.x)).mean())  # ... far below its swarm


def test_pso_then_pattern_search_rosenbrock():
  # The swarm stalls in Rosenbrock's curved valley, far from its minimum at (1, ..., 1) (8.2 measured); pattern
  # search follows the valley down to 0.32 before MATLAB's evaluation limit (2000 N) stops it, the first half of
  # the coordinates within 1e-2 of 1.
  state = _run_pso(rosenbrock, 0)
  ps = _run_ps(rosenbrock, state.best_x)
  assert float(ps.f) < 0.1 * float(state.best_f)
  assert np.linalg.norm(ps.x - 1.0) < 0.5 * np.linalg.norm(state.best_x - 1.0)
  np.testing.assert_allclose(ps.x[: D // 2], 1.0, atol=1e-2)
  assert int(pattern_search.exit_flag(ps, *pattern_search.default_limits(D))) == pattern_search.MAX_EVALUATIONS


def test_pso_is_deterministic_by_seed():
  a, b, c = _run_pso(sphere, 3, max_iterations=30), _run_pso(sphere, 3, max_iterations=30), _run_pso(sphere, 4, 100, 30)
  np.testing.assert_array_equal(a.best_x, b.best_x)
  assert not np.array_equal(a.best_x, c.best_x)


def test_pso_init_matches_matlab():
  state = pso.init(jax.random.key(0), LOWER, UPPER, 100, 10)
  assert state.x.shape == (100, D) and bool(jnp.all((state.x >= -5) & (state.x <= 5)))
  assert bool(jnp.all(jnp.abs(state.v) <= 10))  # r = min(ub - lb, 2000) = 10
  assert float(state.inertia) == pytest.approx(1.1)  # max(InertiaRange)
  assert int(state.neighbors) == 25  # max(2, floor(100 * 0.25))
  assert pso.default_swarm_size(D) == 100 and pso.default_max_iterations(D) == 2800
  x, _ = pso.ask(jax.random.key(1), state)
  np.testing.assert_array_equal(x, state.x)  # the initial swarm is evaluated first


def test_pso_initial_swarm_is_matlabs_initial_swarm_matrix():
  uniform = pso.init(jax.random.key(0), LOWER, UPPER, 10, 5)
  given = np.array([np.full(D, 1.0), np.full(D, 9.0)])  # the second row outside the bounds
  state = pso.init(jax.random.key(0), LOWER, UPPER, 10, 5, initial_swarm=given)
  np.testing.assert_array_equal(state.x[0], given[0])
  np.testing.assert_array_equal(state.x[1], np.full(D, 5.0))  # clipped to the bounds
  np.testing.assert_array_equal(state.x[2:], uniform.x[2:])  # the rest as without it
  np.testing.assert_array_equal(state.v, uniform.v)
  for bad in (np.zeros((11, D)), np.zeros((2, D + 1)), np.zeros(D)):
    with pytest.raises(ValueError, match="initial_swarm"):
      pso.init(jax.random.key(0), LOWER, UPPER, 10, 5, initial_swarm=bad)


def _told(state, f):
  x, state = pso.ask(jax.random.key(0), state)
  return pso.tell(state, x, f(x))


def test_pso_inertia_and_neighbourhood_rules():
  state = _told(pso.init(jax.random.key(0), LOWER, UPPER, 100, 50), sphere)  # the initial swarm
  assert float(state.inertia) == pytest.approx(1.1) and int(state.neighbors) == 25

  # An improving iteration: c = max(0, c - 1) = 0 < 2, so W doubles (clamped at 1.1); N resets.
  improved = pso.tell(state._replace(inertia=jnp.asarray(0.3), neighbors=jnp.asarray(75)), state.x, sphere(state.x) - 1)
  assert int(improved.stall) == 0 and float(improved.inertia) == pytest.approx(0.6)
  assert int(improved.neighbors) == 25

  # Stalled iterations: c grows, N grows by minN up to the swarm size, W halves once c > 5.
  s = state._replace(inertia=jnp.asarray(0.8))
  worse = jnp.full(100, jnp.inf)
  sizes, inertias = [], []
  for _ in range(7):
    s = pso.tell(s, s.x, worse)
    sizes.append(int(s.neighbors))
    inertias.append(float(s.inertia))
  assert sizes == [50, 75, 100, 100, 100, 100, 100]
  assert [int(c) for c in (s.stall,)] == [7]
  # c = 1: doubles (clamped to 1.1); c = 2..5: unchanged; c = 6, 7: halves.
  np.testing.assert_allclose(inertias, [1.1, 1.1, 1.1, 1.1, 1.1, 0.55, 0.275])


def test_pso_inertia_clamped_to_range():
  state = _told(pso.init(jax.random.key(0), LOWER, UPPER, 10, 50), sphere)
  s = state._replace(inertia=jnp.asarray(0.15), stall=jnp.asarray(6))
  s = pso.tell(s, s.x, jnp.full(10, jnp.inf))
  assert float(s.inertia) == pytest.approx(0.1)  # 0.075 clamped to min(InertiaRange)


def test_pso_clipping_zeroes_velocity():
  state = _told(pso.init(jax.random.key(0), LOWER, UPPER, 20, 50), sphere)
  state = state._replace(v=jnp.full((20, D), 100.0), inertia=jnp.asarray(1.0))
  x, s = pso.ask(jax.random.key(5), state)
  at_bound = (x == 5.0) | (x == -5.0)
  assert bool(jnp.all((x >= -5) & (x <= 5)))
  assert bool(jnp.any(at_bound)) and bool(jnp.all(jnp.where(at_bound, s.v == 0, True)))


def test_pso_non_finite_velocity_keeps_old():
  state = _told(pso.init(jax.random.key(0), LOWER, UPPER, 10, 50), sphere)
  # An infinite personal best makes particle 0's new velocity non-finite; it keeps
  # its old one (small, from the middle of the box, so no clipping interferes).
  state = state._replace(p=state.p.at[0, 0].set(jnp.inf), x=state.x.at[0, 0].set(0.0), v=state.v.at[0, 0].set(0.01))
  x, s = pso.ask(jax.random.key(2), state)
  assert float(s.v[0, 0]) == pytest.approx(0.01) and float(x[0, 0]) == pytest.approx(0.01)


def test_pso_stall_test():
  state = pso.init(jax.random.key(0), LOWER, UPPER, 10, 100)
  flat = state._replace(iteration=jnp.asarray(21), history=state.history.at[:22].set(3.0))
  assert int(pso.exit_flag(flat)) == pso.STALLED
  moving = flat._replace(history=flat.history.at[21].set(3.0 - 1e-5))  # 1e-5 / 3 > 1e-6
  assert int(pso.exit_flag(moving)) == pso.RUNNING
  early = flat._replace(iteration=jnp.asarray(20))  # needs k > MaxStallIterations
  assert int(pso.exit_flag(early)) == pso.RUNNING
  assert int(pso.exit_flag(flat._replace(iteration=jnp.asarray(100), history=state.history))) == pso.MAX_ITERATIONS


def test_pattern_search_poll_order_scale_and_bounds():
  lower, upper = np.zeros(D), np.full(D, 0.06)
  state = pattern_search.init(np.full(D, 0.03), 0.0, lower, upper)
  np.testing.assert_allclose(state.scale, 0.0625)  # 2^round(log2(0.06))
  points = pattern_search.ask(state)
  assert points.shape == (2 * D, D)
  np.testing.assert_allclose(points[0], np.r_[0.06, np.full(D - 1, 0.03)])  # +e1, projected
  np.testing.assert_allclose(points[D], np.r_[0.0, np.full(D - 1, 0.03)])  # -e1, projected


def test_pattern_search_opportunistic_vs_complete_and_mesh():
  state = pattern_search.init(np.zeros(D), 10.0, LOWER, UPPER)
  points = pattern_search.ask(state)
  fitness = jnp.full(2 * D, 20.0).at[3].set(9.0).at[5].set(1.0)
  first = pattern_search.tell(state, points, fitness)
  np.testing.assert_array_equal(first.x, points[3])  # the first improving point in poll order
  assert float(first.mesh) == pytest.approx(2.0)  # expanded
  best = pattern_search.tell(state, points, fitness, complete=True)
  np.testing.assert_array_equal(best.x, points[5])
  failed = pattern_search.tell(state, points, jnp.full(2 * D, 20.0))
  np.testing.assert_array_equal(failed.x, state.x)
  assert float(failed.mesh) == pytest.approx(0.5)  # contracted
  assert int(failed.evaluations) == 1 + 2 * D


def test_pattern_search_sphere_converges_to_mesh_tolerance():
  ps = _run_ps(sphere, np.full(D, -3.0))
  assert int(pattern_search.exit_flag(ps, *pattern_search.default_limits(D))) == pattern_search.MESH_TOLERANCE
  np.testing.assert_allclose(ps.x, 1.0, atol=1e-5)


# The augmented Lagrangian, on the unit box of 14 variables as 7 (t_on, t_off) pairs, with constraints whose
# solution is worked by hand.
_BOX = (np.zeros(D), np.ones(D))


def _run_gradient(f, c, x0, steps):
  """The optimizer's loop as a stage drives it: the line search's values, then the derivatives where it moved."""
  df, dc = jax.vmap(jax.grad(f)), jax.vmap(jax.jacfwd(c))
  f, c = jax.vmap(f), jax.vmap(c)
  state = gradient.init(x0, *_BOX, c(jnp.asarray(x0)).shape[-1])
  x = gradient.points(state)
  state = gradient.linearized(state, f(x), df(x), c(x), dc(x))
  for _ in range(steps):
    t = gradient.trials(state)
    flat = t.reshape(-1, D)
    state = gradient.accept(state, f(flat).reshape(t.shape[:2]), c(flat).reshape(*t.shape[:2], -1))
    x = gradient.points(state)
    state = gradient.linearized(state, f(x), df(x), c(x), dc(x))
  return state


def test_box():
  # A start outside the box is clipped into it.
  state = gradient.init(np.array([[2.0, -1.0, 0.5, 0.25]]), np.zeros(4), 2 * np.ones(4), 1)
  np.testing.assert_allclose(gradient.points(state), [[2.0, 0.0, 0.5, 0.25]])


# By hand: min |x - a|^2 over the box with x_0 + x_7 <= 0.8, x_13 <= 0.55 and every pair in order, x_i <= x_{i+7}.
# Unconstrained, x = a; the first constraint moves x_0 and x_7 down by 0.15 each (multiplier 2 * 0.15); the pair
# (x_6, x_13) wants (1.2, 0.6), out of order and past the box, and meets at 0.55, on x_13's limit: from
# stationarity, the order's multiplier is 2 (1.2 - 0.55) = 1.3 and the limit's 1.3 + 2 (0.6 - 0.55) = 1.4.
_A = np.array([0.2, 0.1, 0.3, 0.1, 0.4, 0.2, 1.2, 0.9, 0.6, 0.7, 0.5, 0.8, 0.6, 0.6])
_WANT = _A.copy()
_WANT[[0, 7]] -= 0.15
_WANT[[6, 13]] = 0.55
_MULTIPLIERS = [0.3, 1.4, 0, 0, 0, 0, 0, 0, 1.3]


def _quadratic(x):
  return jnp.sum((x - _A) ** 2)


def _constraints(x):
  return jnp.concatenate([jnp.stack([x[0] + x[7] - 0.8, x[13] - 0.55]), x[:7] - x[7:]])


# The augmented Lagrangian meets its constraints as the multipliers converge, not at once: 0.075 from the solution
# after 60 steps, 1e-5 after 120 (measured, float32); 1e-3.
_AL_TOL = 1e-3


def test_augmented_lagrangian_finds_the_constrained_minimum():
  x0 = np.random.default_rng(1).uniform(0, 1, size=(3, D))
  state = _run_gradient(_quadratic, _constraints, x0, 120)
  np.testing.assert_allclose(gradient.points(state), np.broadcast_to(_WANT, (3, D)), atol=_AL_TOL)
  np.testing.assert_allclose(state.lam, np.broadcast_to(_MULTIPLIERS, (3, 9)), atol=3 * _AL_TOL)


def test_gradient_starts_are_independent():
  # Each start of a batch follows the path it would follow alone (L-BFGS's
  # inner products and the line search must not mix starts).
  x0 = np.random.default_rng(2).uniform(0, 1, size=(2, D))
  together = _run_gradient(_quadratic, _constraints, x0, 12)
  alone = _run_gradient(_quadratic, _constraints, x0[1:], 12)
  np.testing.assert_allclose(together.u[1], alone.u[0], rtol=1e-5, atol=1e-6)


def test_a_step_that_finds_no_decrease_stays():
  # A cost that is not finite anywhere along the line search: the iterate stays where it was.
  x0 = np.full((1, D), 0.5)
  state = gradient.init(x0, *_BOX, 1)
  state = gradient.linearized(state, jnp.ones(1), jnp.ones((1, D)), jnp.zeros((1, 1)), jnp.zeros((1, 1, D)))
  a = len(gradient.DEFAULTS.ratios)
  moved = gradient.accept(state, jnp.full((1, a), jnp.nan), jnp.zeros((1, a, 1)))
  np.testing.assert_array_equal(gradient.points(moved), x0)
