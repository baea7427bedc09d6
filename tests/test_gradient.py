"""Derivatives through the rollout (the exact law's, every constraint's), the gradient stage, the sensitivity."""

import dataclasses
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pitchjax
from pitchjax import flight, model, objective, paper, sensitivity, sim, solve, timings

N_MTG = len(model.PAPER.mtgs)

# Central differences with h = 1e-6 s in float64, at a point where no time meets another (within h): truncation
# (h^2 f'''/6) and round-off (eps/h) are both about 1e-9 of a derivative here.  Measured: 2e-8 relative at worst
# (v_x, the ROM's extremes, the torque and load peaks, the miss at the plate); 1e-6.
_H = 1e-6
_FD_RTOL = 1e-6
# The smoothed law: central differences on its edges of width w are off by about (h / w)^2, 1e-4 (7e-5 measured).
_FD_RTOL_SMOOTH = 3e-4
# One-sided differences (h = 1e-7 s) against the one-sided derivative: their error is h f'' / 2, 1e-4 of it measured.
_H_SIDE = 1e-7
_SIDE_RTOL = 1e-3


def _fd(arm, x, width, fn):
  """Central differences of ``fn(points, trajectories)`` (batched), from one batched rollout of 2 x 14 points."""
  steps = _H * np.eye(x.size)
  points = np.concatenate([x + steps, x - steps])
  value = np.asarray(fn(jnp.asarray(points), sim.simulate(arm, points, width=width, validate=False)), dtype=float)
  return (value[: x.size] - value[x.size :]) / (2 * _H)


def _problem(arm):
  """A problem with every kind of constraint function: a joint-load limit, an aim at the plate, a band at release."""
  return objective.Problem(
    arm,
    load_limits={"elbow_varus": 1.0},
    aim=flight.Aim(target=flight.target_of("middle")),
    release_limits={"elbow": (20.0, 30.0)},
  )


def test_every_derivative_matches_central_differences(x64, random_x):
  # The exact law (and the smoothed one) at a random point, where no time meets another: v_x and every
  # constraint function, the ROM's extremes, the torque peaks, a joint load's peak, the miss at the plate, the
  # elbow's angle at release against its band.
  arm = pitchjax.load_model()
  problem = _problem(arm)
  names = objective.constraint_names(arm)
  x = random_x[0]
  points = np.concatenate([x[None], x + _H * np.eye(x.size), x - _H * np.eye(x.size)])
  for width, rtol in ((0.0, _FD_RTOL), (1e-4, _FD_RTOL_SMOOTH)):
    lin = jax.tree.map(np.asarray, problem.linearize(points, width))
    values = np.concatenate([lin.evaluation.ball_velocity[:, :1], lin.evaluation.constraints], axis=1)
    with np.errstate(invalid="ignore"):  # the unlimited loads' -inf
      fd = (values[1 : 1 + x.size] - values[1 + x.size :]) / (2 * _H)  # (14, 1 + m)
    got = np.concatenate([lin.d_vx[:1], lin.d_constraints[0]])  # (1 + m, 14)
    kinds = {"vx": [0]}
    for i, name in enumerate(names, start=1):
      if np.isfinite(values[0, i]) and not name.startswith(("timing", "load")) or name == "load elbow_varus":
        kinds.setdefault(name.split()[0], []).append(i)
    assert set(kinds) == {"vx", "rom", "torque", "load", "aim", "release"}
    assert values[0, kinds["aim"][0]] > 0  # the ball misses the target: the miss is differentiable there
    for kind, rows in kinds.items():
      for i in rows:
        assert np.linalg.norm(got[i] - fd[:, i]) <= rtol * np.linalg.norm(fd[:, i]), (width, kind, names[i - 1])
      # Each kind moves with the timings (an extreme reached at the start, Table II's state, does not: its 0 too).
      assert max(np.linalg.norm(fd[:, i]) for i in rows) > 1, kind
  # The timing constraints are linear: 1 ms per ms.
  timing = [i for i, name in enumerate(names) if name.startswith("timing")]
  np.testing.assert_allclose(lin.d_constraints[0][timing], 1e3 * np.c_[np.eye(N_MTG), -np.eye(N_MTG)], atol=1e-12)


def _vx(arm):
  n_steps, dt = sim.steps(paper.DURATION, sim.DEFAULT_DT)
  return jax.jit(lambda x: sim.rollout(arm, x, n_steps, dt).ball_vel[-1, 0])


def _sides(f, x, i):
  """The one-sided differences of ``f`` at ``x`` in timing i: (from above, from below)."""
  e = _H_SIDE * np.eye(x.size)[i]
  return (f(x + e) - f(x)) / _H_SIDE, (f(x) - f(x - e)) / _H_SIDE


def test_where_times_meet_the_derivative_is_one_sided(x64, random_x):
  # A bound, two switches of different MTGs, and an MTG's own pair: the derivative is the one from the side the
  # sort keeps (sim.time_grid), which a projected step at a bound needs: from above at 0, from below at the end.
  arm = pitchjax.load_model()
  vx = _vx(arm)
  # Forward mode, as the gradient methods differentiate (objective.Problem.linearize: jax.jacfwd).
  derivative = jax.jit(lambda x, i: jax.jvp(vx, (x,), (jnp.eye(x.size, dtype=x.dtype)[i],))[1])
  x = random_x[0]
  at = {}
  x_on = x.copy()
  x_on[0] = 0.0  # MAR's onset at the start
  at["onset at 0"] = (x_on, 0, 0)
  x_off = x.copy()
  x_off[N_MTG + 1] = paper.DURATION  # H_FLX's offset at the end
  at["offset at the end"] = (x_off, N_MTG + 1, 1)
  x_tie = x.copy()
  x_tie[2] = x_tie[N_MTG + 1]  # IR's onset on H_FLX's offset: the onset sorts first, so from below for it ...
  at["onset on another's offset"] = (x_tie, 2, 1)
  at["offset on another's onset"] = (x_tie, N_MTG + 1, 0)  # ... and from above for the offset
  for name, (point, i, side) in at.items():
    got = float(derivative(point, i))
    want = float(_sides(vx, point, i)[side])
    assert got == pytest.approx(want, rel=_SIDE_RTOL), name
  # An MTG's own pair that meets (left off): the reversed pair acts negatively (sim.time_grid), so v_x goes
  # through it smoothly, and the derivative says what turning the MTG on would do.
  x_off_mtg = x.copy()
  x_off_mtg[3] = x_off_mtg[N_MTG + 3]
  above, below = _sides(vx, x_off_mtg, 3)
  assert float(above) == pytest.approx(float(below), rel=_SIDE_RTOL)
  assert float(derivative(x_off_mtg, 3)) == pytest.approx(float(below), rel=_SIDE_RTOL) and abs(float(below)) > 1


def test_a_window_that_closes_reads_no_torque(arm, paper_x):
  # Table IV leaves E_FLX off (t_on = t_off = 0): its window, a step of length 0, acts for no time, and the
  # elbow's torque peak is E_EXT's alone, as with E_FLX's times anywhere else that meets.
  moved = paper_x.copy()
  moved[3] = moved[N_MTG + 3] = 0.0123
  peaks = [float(sim.summarize(sim.simulate(arm, x)).mtg_peak[3]) for x in (paper_x, moved)]
  assert peaks[0] == pytest.approx(peaks[1], rel=1e-6)


@pytest.mark.end_to_end
def test_the_gradient_stage_descends_and_counts_what_it_asks_for(arm):
  starts, steps = 3, 4
  r = solve.optimize(arm, method="gradient", starts=starts, gradient_iterations=steps, seed=0, initial_sample=0)
  (stage,) = r.stages
  trials = len(pitchjax.optim.gradient.DEFAULTS.ratios)
  assert stage["gradients"] == r.n_gradients == starts * (steps + 1)
  assert stage["rollouts"] == r.n_rollouts == starts * trials * steps
  # Its random starts, by the paper's cost: the descent's best is better than the best of them.
  x0 = objective.Problem(arm).sample(jax.random.fold_in(jax.random.key(0), 2), starts)
  start_cost = objective.walled_cost(objective.Problem(arm).eval(x0))
  assert float(r.evaluation.cost) < start_cost.min()
  x = np.concatenate([r.timings.t_on, r.timings.t_off])
  assert np.all((x >= 0) & (x <= arm.definition.duration))


@pytest.mark.end_to_end
def test_the_gradient_stage_improves_a_swarms_end(arm):
  swarm = {"swarm_size": 8, "max_iterations": 3, "seed": 1, "initial_sample": 16, "penalty": 0.3}
  r = solve.optimize(arm, solve.preset("matlab"), method="pso+gradient", gradient_iterations=6, starts=1, **swarm)
  pso_stage, gradient_stage = r.stages
  assert [s["method"] for s in r.stages] == ["pso", "gradient"]
  assert gradient_stage["best_cost"] < pso_stage["best_cost"]  # strictly: the descent moved the end


@pytest.mark.end_to_end
def test_a_gradient_run_is_checkpointed_budgeted_and_resumes_to_the_same_result(arm):
  config = solve.preset("default", method="sample+gradient", initial_sample=16, starts=2, gradient_iterations=3, seed=0)
  states = []
  whole = solve.optimize(arm, config, checkpoint=states.append)
  assert [list(s["finished"]) for s in states] == [["sample"], ["sample", "gradient"]]
  resumed = solve.optimize(arm, resume=states[0])  # stopped after the sample: the descent runs again
  np.testing.assert_array_equal(np.asarray(resumed.timings.t_on), np.asarray(whole.timings.t_on))
  assert (resumed.n_rollouts, resumed.n_gradients) == (whole.n_rollouts, whole.n_gradients)
  # A budget that the descent's third step would pass (a linearization at its price): the run ends before it.
  spent = whole.n_rollouts + config.gradient_price * whole.n_gradients
  capped = solve.optimize(arm, config, budget=int(spent) - 1)
  assert capped.budget_spent and capped.n_rollouts + config.gradient_price * capped.n_gradients < spent


# The default precision's derivatives against float64 central differences: a
# float32 rollout's gradient carries round-off of about 1e-4 relative, and the
# exact law's kinks (_FD_RTOL) come on top.
_F32_RTOL = 3e-3


def test_sensitivity_matches_central_differences(arm, paper_x, random_x):
  # The exact law's derivative, at a point where it is two-sided (no timing on a bound or a tie).
  s = sensitivity.sensitivity(arm, random_x[0])  # the precision a user gets
  assert s.speed.shape == s.vx.shape == (2 * N_MTG,)
  rtol = _FD_RTOL if jax.config.jax_enable_x64 else _F32_RTOL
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
  assert np.linalg.norm(got - fd) <= _FD_RTOL * np.linalg.norm(fd)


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
  np.testing.assert_allclose(s.fixed, fd, rtol=_FD_RTOL, atol=1e-9)
  assert np.all(np.abs(s.fixed) > 1e-4)  # each moves the ball: the test compares something


def test_parameter_sensitivity_by_differences_matches_forward_mode(x64):
  # Both readings at an optimum (its active set read off it), the same parameters as the test above (one compile of
  # the forward mode's Jacobian).  Measured: 6e-8 relative at most, within the central differences' bound above.
  arm = pitchjax.load_model()
  x = timings.as_array(timings.load(pathlib.Path(__file__).resolve().parent / "data" / "optimum_27149.json"))
  names = ("forearm.mass", "upper_arm.length", "IR.t_max", "c1", "trunk_rotation.qdot0")
  forward, differences = (
    sensitivity.parameters(arm, x, names=names, validate=False, derivatives=d) for d in sensitivity.DERIVATIVES
  )
  assert differences.active == forward.active and len(forward.active) >= 2
  np.testing.assert_allclose(differences.fixed, forward.fixed, rtol=_FD_RTOL)
  np.testing.assert_allclose(differences.optimum, forward.optimum, rtol=_FD_RTOL)
  assert np.all(np.abs(forward.optimum - forward.fixed) > 1e-3)  # the envelope reading differs: it is compared too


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
  with pytest.raises(ValueError, match="derivatives must be one of"):
    sensitivity.parameters(arm, paper_x, derivatives="reverse")
  if arm.params.t_max.dtype != jnp.float64:
    with pytest.raises(ValueError, match="central differences need float64"):
      sensitivity.parameters(arm, paper_x, derivatives="differences")


@pytest.mark.end_to_end
def test_gradient_searches_side_by_side_end_as_they_would_alone(arm):
  """solve.SideBySide answers the gradient stages' linearizations of several searches as one batch, each row under
  its own search's release bands (both hold the elbow at release, in different bands: side by side and alone, one
  program)."""
  config = solve.preset("default", method="sample+gradient", initial_sample=16, starts=2, gradient_iterations=3)
  bands = ({"elbow": (0, 170)}, {"elbow": (60, 70)})
  configs = [dataclasses.replace(config, seed=s, release_limits=b) for s, b in enumerate(bands)]
  side = solve.SideBySide(arm, configs).run()
  alone = solve.optimize(arm, configs[1])
  assert (side[1].n_rollouts, side[1].n_gradients) == (alone.n_rollouts, alone.n_gradients) > (0, 0)
  np.testing.assert_allclose(timings.as_array(side[1].timings), timings.as_array(alone.timings), atol=1e-6)
  assert float(side[1].evaluation.cost) == pytest.approx(float(alone.evaluation.cost), rel=1e-5)
  with pytest.raises(ValueError, match="gradient stage differentiates the model as loaded"):
    solve.SideBySide(arm, configs, factors=[{"trunk.mass": 1.1}, {}])
