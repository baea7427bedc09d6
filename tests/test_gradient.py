"""Gradients through the smoothed MJX rollout, the gradient methods and the sensitivity."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pitchjax
from pitchjax import flight, mtg, objective, paper, sensitivity, sim, solve
from pitchjax.timings import N_MTG

# Central differences with step h on activation edges of width w are off by
# about (h / w)^2 relative: h = 1e-6 s on w = 1e-4 s gives 1e-4.
_H = 1e-6
_FD_RTOL = 1e-4
# The exact law's cost is smooth but for kinks of the size of RK4's error where a
# switch crosses a point of the regular grid (0.1 % of a component measured); 2e-3.
_FD_RTOL_EXACT = 2e-3


def _fd(arm, x, width, fn):
  """Central differences of ``fn(points, trajectories)`` (batched), from one batched rollout of 2 x 14 points."""
  steps = _H * np.eye(x.size)
  points = np.concatenate([x + steps, x - steps])
  value = np.asarray(fn(jnp.asarray(points), sim.simulate(arm, points, width=width, validate=False)), dtype=float)
  return (value[: x.size] - value[x.size :]) / (2 * _H)


def _penalized(arm):
  return jax.vmap(lambda p, t: objective.penalized_cost(objective.evaluate_trajectory(arm, p, t)))


def test_gradient_matches_central_differences(x64, paper_x, random_x):
  arm = pitchjax.load_model()
  problem = objective.Problem(arm)
  # A random point (infeasible: the penalties' gradients count too), where no switch
  # meets a bound, a grid point or another switch, so the cost is differentiable.
  for x in random_x[:1]:
    for width, rtol in ((mtg.DEFAULT_WIDTH, _FD_RTOL), (0.0, _FD_RTOL_EXACT)):
      _, ev, grad = problem.value_and_grad(x[None], width)
      fd = _fd(arm, x, width, _penalized(arm))
      assert np.linalg.norm(grad[0] - fd) <= rtol * np.linalg.norm(fd)
    assert bool(ev.feasible[0]) is False
  # Table IV's timings: E_FLX's t_on = t_off and H_FLX's t_off at the bound, where the
  # derivatives are one-sided (for both laws: the grid's steps start there); finite all the same.
  for width in (mtg.DEFAULT_WIDTH, 0.0):
    _, _, grad = problem.value_and_grad(paper_x[None], width)
    assert np.all(np.isfinite(grad)) and np.any(grad != 0)


@pytest.mark.end_to_end
def test_gradient_method_descends_and_keeps_timings_valid(arm):
  r = solve.optimize(arm, method="gradient", starts=2, gradient_iterations=4, seed=0)
  (stage,) = r.stages
  assert stage["gradients"] == r.n_gradients == 8 and r.n_rollouts == 8
  costs = [c for _, _, c, _, _ in r.history]
  assert len(costs) == 4 and all(b <= a for a, b in zip(costs, costs[1:], strict=False))
  assert float(r.evaluation.cost) == pytest.approx(costs[-1], rel=1e-5)
  assert np.all(r.timings.t_on <= r.timings.t_off)
  x = np.concatenate([r.timings.t_on, r.timings.t_off])
  assert np.all((x >= 0) & (x <= r.config.duration))


@pytest.mark.end_to_end
def test_pso_plus_gradient_keeps_the_better(arm):
  swarm = {"swarm_size": 8, "max_iterations": 3, "seed": 1}
  alone = solve.optimize(arm, solve.preset("matlab"), method="pso", **swarm)
  r = solve.optimize(arm, solve.preset("matlab"), method="pso+gradient", gradient_iterations=3, **swarm)
  assert [s["method"] for s in r.stages] == ["pso", "gradient"]
  assert r.stages[0]["best_cost"] == alone.stages[0]["best_cost"]  # same seed, same swarm
  assert float(r.evaluation.cost) <= float(alone.evaluation.cost) * (1 - 1e-6) or float(
    r.evaluation.cost
  ) == pytest.approx(float(alone.evaluation.cost), rel=1e-5)


# The default precision's derivatives against float64 central differences: a
# float32 rollout's gradient carries round-off of about 1e-4 relative, and the
# exact law's kinks (_FD_RTOL_EXACT) come on top.
_F32_RTOL = 3e-3


def test_sensitivity_matches_central_differences(arm, paper_x, random_x):
  # The exact law's derivative, at a point where it is two-sided (no timing on a bound or a tie).
  s = sensitivity.sensitivity(arm, random_x[0])  # the precision a user gets
  assert s.speed.shape == s.vx.shape == (2 * N_MTG,)
  rtol = _FD_RTOL_EXACT if jax.config.jax_enable_x64 else _F32_RTOL
  with jax.enable_x64(True):
    arm64 = pitchjax.load_model()
    for got, fn in (
      (s.vx, lambda p, t: t.ball_vel[:, -1, 0]),
      (s.speed, lambda p, t: jnp.linalg.norm(t.ball_vel[:, -1], axis=-1)),
    ):
      fd = 1e-3 * _fd(arm64, random_x[0], 0.0, fn)  # per ms
      assert np.linalg.norm(got - fd) <= rtol * np.linalg.norm(fd)
  assert np.all(np.isfinite(sensitivity.sensitivity(arm, paper_x).vx))  # one-sided at its bounds and tie
  with pytest.raises(ValueError, match="width"):
    sensitivity.sensitivity(arm, paper_x, width=-1e-4)


def test_the_crossing_point_s_gradient_matches_central_differences(x64, random_x):
  """Where the ball crosses the plate (height, side), differentiated through the rollout and the flight."""
  arm = pitchjax.load_model()
  n_steps, dt = sim.steps(paper.DURATION, sim.DEFAULT_DT)

  def crossing(x):
    return flight.pitch(arm, sim.rollout(arm, x, n_steps, dt)).flight.pos[-1, 1:]

  x = random_x[0]
  got = np.asarray(jax.jit(jax.jacfwd(crossing))(jnp.asarray(x))).T  # (14, 2): per timing
  fd = _fd(arm, x, 0.0, lambda p, t: flight.pitch(arm, t).flight.pos[:, -1, 1:])
  assert np.linalg.norm(got - fd) <= _FD_RTOL_EXACT * np.linalg.norm(fd)


def test_parameter_sensitivity_matches_central_differences(x64, random_x):
  # The fixed-timings reading against central differences of the same traced
  # scaling (tests/test_athlete.py checks that scaling against the MJCF that
  # MjSpec builds); the envelope reading is checked against re-optimizing in
  # benchmarks/sensitivity.py (minutes of searches).
  arm = pitchjax.load_model()
  names = ("forearm.mass", "upper_arm.length", "IR.t_max", "c1", "trunk_rotation.qdot0")
  s = sensitivity.parameters(arm, random_x[0], names=names, at_optimum=False)
  assert s.optimum is None and s.fixed.shape == (len(names),)
  n_steps, dt = sim.steps(paper.DURATION, sim.DEFAULT_DT)
  fn = sensitivity._parameter_jacobian(arm, names, n_steps, dt, sim.DEFAULT_INTEGRATOR)
  h, x = 1e-6, jnp.asarray(random_x[0])
  fd = [0.01 * (fn(x, h * e)[0][0] - fn(x, -h * e)[0][0]) / (2 * h) for e in jnp.eye(len(names))]
  np.testing.assert_allclose(s.fixed, fd, rtol=_FD_RTOL_EXACT, atol=1e-9)
  assert np.all(np.abs(s.fixed) > 1e-4)  # each moves the ball: the test compares something


def test_the_envelope_reading_on_a_problem_worked_by_hand():
  # max f = -(x0 - p)^2 - x1^2 - (x2 - 1)^2 over x0 - c p <= 0 (active), x1 - 5 <= 0 (not), x2 held at its
  # bound 0 (which p does not move).  By hand, at p = 1, c = 0.5: x0 = c p, f = -(1 - c)^2 p^2 - 1, so
  # df/dp = -2 (1 - c)^2 p = -0.5, against -1 at fixed x; the multiplier 2 p (1 - c) = 1.
  p, c = 1.0, 0.5
  x = np.array([c * p, 0.0, 0.0])
  f_x, f_p = np.array([-2 * (x[0] - p), -2 * x[1], -2 * (x[2] - 1)]), np.array([2 * (x[0] - p)])
  g = np.array([x[0] - c * p, x[1] - 5.0])
  g_x, g_p = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), np.array([[-c], [0.0]])
  d, active, lam, residual = sensitivity.envelope(f_x, f_p, g, g_x, g_p, np.array([True, True, False]), 1e-6)
  assert active.tolist() == [0] and residual == pytest.approx(0.0, abs=1e-12)
  np.testing.assert_allclose(lam, [1.0], rtol=1e-12)
  np.testing.assert_allclose(d, [-0.5], rtol=1e-12)
  # The bound's timing counted as free would leave its df/dx unexplained: the residual says so.
  assert sensitivity.envelope(f_x, f_p, g, g_x, g_p, np.ones(3, bool), 1e-6)[3] > 0.5


def test_parameter_sensitivity_refuses_unknown_parameters_and_mjx(arm, paper_x):
  with pytest.raises(ValueError, match="unknown parameter 'forearm.color'"):
    sensitivity.parameters(arm, paper_x, names=("forearm.color",))
  with pytest.raises(ValueError, match="chain"):
    sensitivity.parameters(pitchjax.load_model(dynamics="mjx"), paper_x)
