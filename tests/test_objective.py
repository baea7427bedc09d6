"""The cost, each constraint's penalty, and the batch objective (paper, section III.A)."""

import json
import pathlib

import jax.numpy as jnp
import numpy as np
import pytest

import pitchjax
from pitchjax import model, objective, sim

# Violations are computed from the inputs by a max and a subtraction: exact up
# to float32 rounding of angles converted to degrees.
_TOL = 1e-4


def _trajectory(q_deg=None, vx=10.0, mtg=None, n=4):
  q = np.tile(np.deg2rad(model.paper.Q0_DEG), (n + 1, 1)) if q_deg is None else np.deg2rad(q_deg)
  vel = np.zeros((n + 1, 3))
  vel[-1, 0] = vx
  mtg = np.zeros((n, 7)) if mtg is None else mtg
  return sim.Trajectory(
    jnp.linspace(0, 0.06, n + 1), jnp.asarray(q), jnp.zeros((n + 1, 5)), jnp.zeros((n + 1, 3)), jnp.asarray(vel),
    jnp.asarray(mtg), jnp.zeros((n, 5)),
  )  # fmt: skip


@pytest.fixture(scope="module")
def good_x():
  return np.asarray(pitchjax.timings.as_array(pitchjax.paper_timings()))


def test_costs_of_a_feasible_point(arm, good_x):
  neg = objective.evaluate_trajectory(arm, good_x, _trajectory(vx=20.0))
  inv = objective.evaluate_trajectory(arm, good_x, _trajectory(vx=20.0), cost="inverse")
  assert bool(neg.feasible) and float(neg.cost) == pytest.approx(-20.0)
  assert float(inv.cost) == pytest.approx(1 / 20.0)


def test_a_ball_thrown_backward_scores_badly(arm, good_x):
  forward = objective.evaluate_trajectory(arm, good_x, _trajectory(vx=1.0))
  backward = objective.evaluate_trajectory(arm, good_x, _trajectory(vx=-30.0))
  assert float(backward.cost) > float(forward.cost)
  inv_f = objective.evaluate_trajectory(arm, good_x, _trajectory(vx=1.0), cost="inverse")
  inv_b = objective.evaluate_trajectory(arm, good_x, _trajectory(vx=-30.0), cost="inverse")
  assert float(inv_b.cost) > float(inv_f.cost)  # the paper's 1/|v_x| would score it 1/30


def test_rom_penalty(arm, good_x):
  q = np.tile(model.paper.Q0_DEG, (5, 1))
  q[2, 3] = model.paper.ROM_DEG[3][0] - 2.0  # elbow 2 deg past its extension limit
  q[3, 0] = model.paper.ROM_DEG[0][1] + 0.5  # trunk 0.5 deg past MAR
  ev = objective.evaluate_trajectory(arm, good_x, _trajectory(q_deg=q, vx=50.0))
  np.testing.assert_allclose(ev.rom, [0.5, 0, 0, 2.0, 0], atol=_TOL)
  assert not bool(ev.feasible)
  assert float(ev.cost) == pytest.approx(1e3 + 2.5, abs=1e-2)


def test_torque_penalty_on_the_net_mtg_torque(arm, good_x):
  mtg = np.zeros((4, 7))
  mtg[1, 3], mtg[1, 4] = 135.0, -30.0  # E_FLX eccentric at 1.5 T_max, E_EXT against it: net 105 > 90
  ev = objective.evaluate_trajectory(arm, good_x, _trajectory(mtg=mtg))
  np.testing.assert_allclose(ev.torque, [0, 0, 0, 15.0, 0], atol=_TOL)


def test_timing_penalty_and_ordering(arm, good_x):
  x = good_x.copy()
  x[4] = x[11] + 0.005  # E_EXT on 5 ms after it is off
  ev = objective.evaluate_trajectory(arm, x, _trajectory(vx=60.0))
  assert float(ev.timing[4]) == pytest.approx(5.0, abs=_TOL)
  feasible = objective.evaluate_trajectory(arm, good_x, _trajectory(vx=-100.0))
  small = objective.evaluate_trajectory(arm, good_x, _trajectory(q_deg=None, vx=60.0)._replace(
    q=_trajectory().q.at[2, 0].add(1e-4)))  # fmt: skip
  assert float(ev.cost) > float(feasible.cost)  # any infeasible point costs more than any feasible one
  assert float(small.cost) < float(ev.cost)  # and more violation costs more


def test_reported_feasibility_tolerates_round_off_only(arm, good_x):
  q = np.tile(model.paper.Q0_DEG, (5, 1))
  # deg past the elbow's extension limit: another device's round-off; half the rollout's accuracy (0.1 deg)
  for excess, expected in ((2e-3, True), (5e-2, False)):
    q[2, 3] = model.paper.ROM_DEG[3][0] - excess
    ev = objective.evaluate_trajectory(arm, good_x, _trajectory(q_deg=q))
    assert not bool(ev.feasible)  # the cost counts any violation ...
    assert bool(objective.feasible_within_tolerance(ev)) == expected  # ... the report only real ones


def test_non_finite_rollout_costs_inf(arm, good_x):
  traj = _trajectory()
  traj = traj._replace(q=traj.q.at[2, 1].set(jnp.nan))
  assert float(objective.evaluate_trajectory(arm, good_x, traj).cost) == np.inf


def test_problem_eval_batch(arm, good_x, random_x):
  problem = objective.Problem(arm)
  batch = np.concatenate([good_x[None], random_x])
  ev = problem.eval(batch)
  assert ev.cost.shape == (4,) and ev.rom.shape == (4, 5)
  traj = pitchjax.simulate(arm, good_x)
  np.testing.assert_allclose(ev.ball_velocity[0], traj.ball_vel[-1], rtol=1e-5, atol=1e-5)
  np.testing.assert_array_equal(problem.lower, 0.0)
  np.testing.assert_array_equal(problem.upper, model.paper.DURATION)


def test_an_optimum_found_on_a_gpu_is_feasible_here(arm):
  # The H200 runs of the default whose optima exceeded the old tolerance (1e-3 deg, 1e-2 N m) on this CPU.
  rows = (pathlib.Path(__file__).parents[1] / "benchmarks/results/robustness_h200.jsonl").read_text().splitlines()
  runs = [r for r in map(json.loads, rows) if r["config"] == "i5kr64t3" and r["seed"] in (3, 6, 8, 9)]
  ev = objective.Problem(arm).eval(np.array([r["timings"] for r in runs]))  # a batch of 4, as above
  assert objective.feasible_within_tolerance(ev).all()
  np.testing.assert_allclose(ev.ball_velocity[:, 0], [r["vx"] for r in runs], rtol=1e-4)


def test_problem_rejects_bad_options(arm):
  with pytest.raises(ValueError, match="cost"):
    objective.Problem(arm, cost="speed")


def test_problems_of_one_configuration_share_one_compiled_objective(arm):
  # A second optimize() call (a new seed) must not compile the batch objective again.
  assert objective.Problem(arm)._eval is objective.Problem(arm)._eval
  assert objective.Problem(arm)._eval is not objective.Problem(arm, cost="inverse")._eval
