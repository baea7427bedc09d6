"""The cost, each constraint's penalty, and the batch objective (paper, section III.A)."""

import json
import logging
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pitchjax
from pitchjax import model, objective, sim

# Violations are computed from the inputs by a max and a subtraction: exact up
# to float32 rounding of angles converted to degrees.
_TOL = 1e-4


def _trajectory(q_deg=None, vx=10.0, peak=None, n=4):
  q = np.tile(np.deg2rad(model.paper.Q0_DEG), (n + 1, 1)) if q_deg is None else np.deg2rad(q_deg)
  vel = np.zeros((n + 1, 3))
  vel[-1, 0] = vx
  peak = np.zeros((n, 5)) if peak is None else peak
  return sim.Trajectory(
    jnp.linspace(0, 0.06, n + 1), jnp.asarray(q), jnp.zeros((n + 1, 5)), jnp.zeros((n + 1, 3)), jnp.asarray(vel),
    jnp.zeros((n, 7)), jnp.zeros((n, 5)), jnp.asarray(peak),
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


def test_torque_penalty_on_the_peak_net_mtg_torque(arm, good_x):
  peak = np.zeros((4, 5))
  peak[1, 3], peak[2, 3] = 105.0, 95.0  # the elbow's net MTG torque peaks at 105 N m in step 1, over its 90
  peak[3, 2] = 160.0  # shoulder rotation at its limit, not past it
  ev = objective.evaluate_trajectory(arm, good_x, _trajectory(peak=peak))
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


def test_exact_penalty_and_the_walled_cost_it_is_ranked_by(arm, good_x):
  q = np.tile(model.paper.Q0_DEG, (5, 1))
  q[2, 3] = model.paper.ROM_DEG[3][0] - 2.0  # 2 deg past the elbow's limit
  for traj, violation in ((_trajectory(q_deg=q, vx=30.0), 2.0), (_trajectory(vx=30.0), 0.0)):
    walled = objective.evaluate_trajectory(arm, good_x, traj)
    penalized = objective.evaluate_trajectory(arm, good_x, traj, penalty=0.3)
    assert float(penalized.cost) == pytest.approx(-30.0 + 0.3 * violation, abs=1e-3)  # crosses no wall
    assert float(objective.walled_cost(penalized)) == pytest.approx(float(walled.cost), abs=1e-3)
  with pytest.raises(ValueError, match="penalty"):
    objective.Problem(arm, penalty=-1.0)


def test_reported_feasibility_tolerates_round_off_only(arm, good_x):
  q = np.tile(model.paper.Q0_DEG, (5, 1))
  # deg past the elbow's extension limit: another device's round-off; half the rollout's accuracy (0.1 deg)
  for excess, expected in ((2e-3, True), (5e-2, False)):
    q[2, 3] = model.paper.ROM_DEG[3][0] - excess
    ev = objective.evaluate_trajectory(arm, good_x, _trajectory(q_deg=q))
    assert not bool(ev.feasible)  # the cost counts any violation ...
    assert bool(objective.feasible_within_tolerance(ev)) == expected  # ... the report only real ones


def test_a_release_band_reads_the_angle_at_release_only(arm, good_x):
  q = np.tile(model.paper.Q0_DEG, (5, 1))
  q[2, 3] = 170.0  # the elbow far outside the band before release: not this term's business
  q[4, 3] = 33.0  # and 3 deg over it at release
  q[4, 1] = -12.5  # horizontal flexion 2.5 deg under its band at release
  bands = {"elbow": (20.0, 30.0), "shoulder_horizontal": (-10.0, np.inf)}
  release = objective.release_bounds(arm.definition, bands)
  ev = objective.evaluate_trajectory(arm, good_x, _trajectory(q_deg=q, vx=30.0), release=release)
  np.testing.assert_allclose(ev.release, [0, 2.5, 0, 3.0, 0], atol=_TOL)
  assert not bool(ev.feasible) and float(ev.cost) == pytest.approx(1e3 + 5.5 + float(ev.rom.sum()), abs=1e-2)
  g = dict(zip(objective.constraint_names(arm), np.asarray(ev.constraints), strict=True))
  assert g["release elbow max"] == pytest.approx(3.0, abs=_TOL) and g["release elbow min"] == pytest.approx(-13.0)
  assert g["release shoulder_horizontal max"] == -np.inf and g["release trunk_rotation min"] == -np.inf
  inside = q.copy()
  inside[4, 1], inside[4, 3] = -10.0, 25.0
  ev = objective.evaluate_trajectory(arm, good_x, _trajectory(q_deg=inside), release=release)
  np.testing.assert_array_equal(ev.release, 0.0)


@pytest.mark.parametrize(
  "bands, message",
  [
    ({"knee": (0, 10)}, "release limits name \\['knee'\\]"),
    ({"elbow": (30, 20)}, "lower <= upper"),
    ({"elbow": (np.nan, 20)}, "lower <= upper"),
    ({"elbow": (np.inf, np.inf)}, "lower <= upper"),
    ({"elbow": 20}, "two numbers"),
    ({"elbow": ("a", 20)}, "two numbers"),
    ([("elbow", (0, 1))], "angle: \\(lower, upper\\)"),
  ],
)
def test_bad_release_bands_are_refused(arm, bands, message):
  with pytest.raises(ValueError, match=message):
    objective.Problem(arm, release_limits=bands)
  if "knee" not in bands:  # a joint is the model's: known only with the model
    with pytest.raises(ValueError, match=message):
      pitchjax.solve.Config(release_limits=bands)


def test_the_batch_objective_holds_the_angle_at_release_in_its_band(arm, good_x, random_x):
  # Through the search's compiled program and its trajectories' program: the band's excess of the simulated
  # angle at release, and no term moves for a band that every point meets.
  batch = np.concatenate([good_x[None], random_x])
  elbow = np.rad2deg(np.asarray(pitchjax.simulate(arm, batch).q[:, -1, 3]))
  lo, hi = np.sort(elbow)[1:3]  # two of the four inside, one under, one over
  problem = objective.Problem(arm, release_limits={"elbow": (lo, hi)})
  want = np.maximum(np.maximum(elbow - hi, lo - elbow), 0)
  assert np.count_nonzero(want) == 2
  free = objective.Problem(arm).eval(batch)
  for ev in (problem.eval(batch), problem.rollout(batch)[0]):
    np.testing.assert_allclose(ev.release[:, 3], want, atol=1e-3)
    np.testing.assert_array_equal(np.delete(ev.release, 3, axis=1), 0.0)
    np.testing.assert_allclose(ev.rom, free.rom, atol=1e-4)
    np.testing.assert_array_equal(ev.feasible, free.feasible & (want == 0))
  wide = objective.Problem(arm, release_limits={"elbow": (-1e3, 1e3)}).eval(batch)
  np.testing.assert_array_equal(wide.release, 0.0)
  np.testing.assert_array_equal(wide.cost, free.cost)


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
  # An exact penalty: the same program's terms, summed on the host; ranked by the wall all the same.
  pen = objective.Problem(arm, penalty=0.3).eval(batch)
  violation = sum(np.sum(getattr(ev, name), axis=-1) for name in objective.CONSTRAINTS)
  np.testing.assert_allclose(pen.cost, -ev.ball_velocity[:, 0] + 0.3 * violation, rtol=1e-6)
  assert np.any(violation > 0)  # the random points break their limits
  np.testing.assert_allclose(objective.walled_cost(pen), ev.cost, rtol=1e-6)


def test_the_optima_of_the_old_grid_break_the_torque_limits(arm):
  # The default's optima found while the torque was read on the regular 0.5 ms grid
  # (issue 18): every one places an onset where the grid hid its eccentric spike.
  log = pathlib.Path(__file__).parents[1] / "benchmarks/results/robustness_h200_regular_grid.jsonl"
  runs = [r for r in map(json.loads, log.read_text().splitlines()) if r["config"] == "i5kr64t3"]
  ev = objective.Problem(arm).eval(np.array([r["timings"] for r in runs]))
  assert len(runs) == 10 and not objective.feasible_within_tolerance(ev).any()
  np.testing.assert_array_less(10.0, ev.torque.max(axis=-1))  # by more than 10 N m each


def test_issue_18s_default_optima_found_on_a_gpu_are_feasible_here(arm):
  # The report tolerance against another device's arithmetic: issue 18's default configuration's
  # optima from an H100 and an H200 (float32 in another order), re-evaluated on this machine.
  results = pathlib.Path(__file__).parents[1] / "benchmarks/results"
  rows = [json.loads(line) for log in ("robustness_gpu.jsonl", "robustness_gpu_final.jsonl")
          for line in (results / log).read_text().splitlines()]  # fmt: skip
  runs = [r for r in rows if r["config"] == "i5kr256t4"]
  ev = objective.Problem(arm).eval(np.array([r["timings"] for r in runs]))
  assert len(runs) == 13 and objective.feasible_within_tolerance(ev).all()
  np.testing.assert_allclose(ev.ball_velocity[:, 0], [r["vx"] for r in runs], rtol=1e-4)


def test_problem_rejects_bad_options(arm):
  with pytest.raises(ValueError, match="cost"):
    objective.Problem(arm, cost="speed")


def test_problems_of_one_configuration_share_one_compiled_objective(arm):
  # A second optimize() call (a new seed) must not compile the batch objective again.
  assert objective.Problem(arm)._eval is objective.Problem(arm)._eval
  assert objective.Problem(arm)._eval is not objective.Problem(arm, cost="inverse")._eval
  assert objective.Problem(arm)._eval is objective.Problem(arm, penalty=0.3)._eval  # applied on the host


def test_a_compiled_rollout_compiles_nothing_at_its_first_call(arm, good_x, caplog):
  # What solve compiles on a thread while a search runs must be the program the result's rollout then calls: else
  # the result compiles it again, after the search.  A duration of its own: a program no other test compiled.
  problem = objective.Problem(arm, duration=0.05)
  problem.compile_rollout()
  with jax.log_compiles(), caplog.at_level(logging.WARNING):
    ev, traj = problem.rollout(good_x[None])
  assert not [r for r in caplog.records if "Finished XLA compilation" in r.getMessage()]
  np.testing.assert_allclose(traj.time[0, -1], 0.05, rtol=1e-6)
  assert np.isfinite(ev.ball_velocity).all()
