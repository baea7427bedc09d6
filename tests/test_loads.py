"""Joint loads (``pitchjax.loads``): against MuJoCo C's ``cfrc_int``, Newton's law, and statics worked by hand."""

import dataclasses
import functools
import json
import pathlib
import types
import unittest.mock

import jax
import mujoco
import numpy as np
import pytest
from test_chain import model_and_site

import pitchjax
from pitchjax import chain, cli, loads, objective, paper, reference, sim, studies, timings

# float64: the chain's Newton-Euler sums and MuJoCo's recursive one are the same
# quantities in another order of arithmetic (observed to agree to 4e-15 of the
# largest component); 1e-9 is the bound and still catches a wrong term.
_TOL_64 = 1e-9
_G = 9.81  # the MJCF's gravity (m/s^2)
# The best known point under a varus limit of 90 N m (benchmarks/results/best_known_varus90.json, copied: a benchmark
# replaces that file when it finds better).
_DATA = pathlib.Path(__file__).resolve().parent / "data"


def _c_loads(m, q, qdot, tau):
  d = mujoco.MjData(m)
  d.qpos[:], d.qvel[:], d.qfrc_applied[:] = q, qdot, tau
  mujoco.mj_forward(m, d)
  mujoco.mj_rnePostConstraint(m, d)
  return d


@pytest.mark.parametrize("which", ["arm", "tree"])
def test_loads_match_mujoco_c(x64, which):
  """Every body's load from its parent, at its first hinge, in its load frame (its hinges', the last undone where it
  has several); on the arm, the 12 components."""
  m, site = model_and_site(which)
  tr = chain.tree(m, site)
  bodies = tuple(b for b in range(1, m.nbody) if m.body_jntnum[b])

  # Eagerly: thousands of scalar operations compile for longer than they run five times.
  def forward(q, qdot, tau):
    return chain.loads(tr, q, qdot, chain.forward(tr, q, qdot, tau), bodies)

  rng = np.random.default_rng(1)
  for _ in range(5):
    q, qdot, tau = rng.normal(size=m.nv) * 2, rng.normal(size=m.nv) * 30, rng.normal(size=m.nv) * 50
    d = _c_loads(m, q, qdot, tau)
    got = np.asarray(forward(q, qdot, tau))
    want = np.array(
      [loads._in_load_frame(m, np, b, d.qpos, d.cfrc_int, d.subtree_com, d.xanchor, d.xmat) for b in bodies]
    )
    np.testing.assert_allclose(got, want, atol=_TOL_64 * np.abs(want).max())
    if which == "arm":
      ids = [bodies.index(b) for b in loads.body_ids(m)]
      np.testing.assert_allclose(loads.anatomical(got[ids]), loads.from_mujoco(m, d), atol=_TOL_64 * np.abs(want).max())


def test_rollout_loads_match_mujoco_c_along_a_pitch(x64, paper_x):
  """The chain's per-step peaks against MuJoCo C stepping the same grid, every RK4 stage.

  MJX's path differs only in ``sim.joint_loads`` (the next test): a rollout of
  it here compiled for 185 s, a third of the suite's float64 pass.
  """
  n_steps = 30
  arm = pitchjax.load_model()
  ref = reference.rollout(arm, paper_x, n_steps, pitchjax.paper.DURATION / n_steps, "rk4", with_loads=True)
  traj = pitchjax.simulate(arm, paper_x, dt=pitchjax.paper.DURATION / n_steps, loads=True)
  np.testing.assert_allclose(traj.load_peak, ref.load_peak, atol=_TOL_64 * ref.load_peak.max())
  assert traj.loads.shape == traj.load_peak.shape == (n_steps + 14, loads.SIZE)
  # A mean of the stages is within their peak, in every step of some length (a step of length 0 has no peak read).
  timed = np.diff(np.asarray(traj.time)) > 0
  assert np.all(np.abs(traj.loads)[timed] <= traj.load_peak[timed] + 1e-9) and not np.all(timed)


def test_the_fine_check_reads_what_the_rollout_reads(x64, random_x):
  # reference.fine_check, what a result is checked by (at 1e-5 s), here on a coarse grid the rollout steps too.
  arm, x, n_steps = pitchjax.load_model(), random_x[0], 30
  check = reference.fine_check(arm, x, dt=pitchjax.paper.DURATION / n_steps)
  traj = pitchjax.simulate(arm, x, dt=pitchjax.paper.DURATION / n_steps, loads=True)
  q = np.rad2deg(np.asarray(traj.q))
  t_max = np.asarray(pitchjax.model.joint_t_max(arm.params))
  rom = np.maximum(np.maximum(arm.rom_deg[:, 0] - q.min(0), q.max(0) - arm.rom_deg[:, 1]), 0)
  np.testing.assert_allclose(check.torque, np.maximum(np.asarray(traj.mtg_peak).max(0) - t_max, 0), atol=1e-6)
  np.testing.assert_allclose(check.rom, rom, atol=1e-6)
  np.testing.assert_allclose(check.release_deg, q[-1], atol=1e-6)
  np.testing.assert_allclose(check.load_peak, np.asarray(traj.load_peak).max(0), rtol=_TOL_64)
  np.testing.assert_allclose(check.ball_vel, traj.ball_vel[-1], atol=1e-9)
  assert check.miss == pytest.approx(pitchjax.flight.miss_from_state(arm, traj.q[-1], traj.qdot[-1]), abs=1e-6)
  assert check.miss > 0  # a random point misses the zone
  assert check.torque.max() > 0 and check.torque.min() == 0  # a random point breaks some limits, not all


def test_joint_loads_on_both_dynamics_paths_match_mujoco_c(x64):
  """``sim.joint_loads``, what a rollout computes its loads by, at random states: the 12 components against C."""
  rng = np.random.default_rng(3)
  for dynamics in pitchjax.model.DYNAMICS:
    arm = pitchjax.load_model(dynamics=dynamics)
    m = arm.mj_model
    fn = functools.partial(sim.joint_loads, arm, loads.NAMES)
    fn = jax.jit(fn) if dynamics == "mjx" else fn  # the chain's scalar arithmetic runs faster than it compiles
    for _ in range(3):
      d = _c_loads(m, rng.normal(size=m.nv) * 2, rng.normal(size=m.nv) * 30, rng.normal(size=m.nv) * 50)
      want = loads.from_mujoco(m, d)
      np.testing.assert_allclose(fn(d.qpos, d.qvel, d.qacc), want, atol=_TOL_64 * np.abs(want).max())


def test_shoulder_force_is_the_arms_mass_times_its_acceleration(x64):
  """Newton's law for the upper arm, forearm, hand and ball: F = sum m (a_com - g), a_com from MuJoCo's Jacobians."""
  arm = pitchjax.load_model()
  m = arm.mj_model
  rng = np.random.default_rng(2)
  q, qdot, tau = rng.normal(size=m.nv), rng.normal(size=m.nv) * 20, rng.normal(size=m.nv) * 50
  d = _c_loads(m, q, qdot, tau)
  upper_arm, _ = loads.body_ids(m)
  force = np.zeros(3)
  for b in range(upper_arm, m.nbody):  # the upper arm's subtree: the bodies after it
    jac, jac_dot = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacBodyCom(m, d, jac, None, b)
    mujoco.mj_jacDot(m, d, jac_dot, None, d.xipos[b], b)
    force += m.body_mass[b] * (jac @ d.qacc + jac_dot @ qdot - m.opt.gravity)
  # The shoulder's frame: y the horizontal-flexion axis, z the humerus (the rotation axis).
  y, z = d.xaxis[m.body_jntadr[upper_arm]], d.xaxis[m.body_jntadr[upper_arm] + 1]
  frame = np.stack([np.cross(y, z), y, z], axis=1)
  frame_loads = chain.loads(arm.tree, q, qdot, d.qacc, (upper_arm,))
  np.testing.assert_allclose(
    np.array(frame_loads[0][:3]), frame.T @ force, rtol=1e-12, atol=1e-12 * np.abs(force).max()
  )


def _static(arm, q):
  """The components of the arm held still at ``q`` (qdot = qacc = 0)."""
  zero = np.zeros(arm.mj_model.nv)
  frame_loads = chain.loads(arm.tree, q, zero, zero, loads.body_ids(arm.mj_model))
  return dict(zip(loads.NAMES, np.array(loads.anatomical(frame_loads)), strict=True))


def _mass_and_reach(m, first):
  """The mass of the bodies from ``first`` on (a subtree: they come last), and their ``sum m d`` along the forearm."""
  forearm = loads.body_ids(m)[1]
  mass = m.body_mass[first:].sum()
  # Along the forearm: its centre of mass, then the hand's and the ball's beyond the wrist (straight wrist).
  wrist = m.body_pos[forearm + 1][2]
  reach = m.body_mass[forearm] * m.body_ipos[forearm][2]
  reach += m.body_mass[forearm + 1] * (wrist + m.body_ipos[forearm + 1][2])
  reach += m.body_mass[forearm + 2] * (wrist + m.body_pos[forearm + 2][2])
  return mass, reach


def test_signs_on_a_static_arm_worked_by_hand(x64):
  """Upper arm out to the side, horizontal; elbow bent 90 deg, forearm pointing at the batter, palm down.

  The elbow holds the forearm, hand and ball up (mass M, first moment R along
  the forearm about the elbow): a force M g up, which is along the flexion axis
  (vertical here: lateral in the anatomical position, so a medial force of -M g),
  and a moment g R about the humerus in the external-rotation sense: the weight
  would turn the forearm down, internally, so the joint resists with a valgus
  (negative varus) moment.  The shoulder holds the whole arm (mass M_a): a
  superior force M_a g, an abduction moment (the weight about the shoulder), and
  the same external-rotation moment g R, a negative internal rotation moment.
  """
  arm = pitchjax.load_model()
  m = arm.mj_model
  upper_arm, forearm = loads.body_ids(m)
  got = _static(arm, np.deg2rad([0.0, 0.0, 0.0, 90.0, 0.0]))
  mass_d, reach = _mass_and_reach(m, forearm)
  mass_a = m.body_mass[upper_arm:].sum()
  abduction = _G * (m.body_mass[upper_arm] * m.body_ipos[upper_arm][2] + mass_d * m.body_pos[forearm][2])
  want = dict.fromkeys(loads.NAMES, 0.0)
  want |= {"elbow_medial_force": -mass_d * _G, "elbow_varus": -_G * reach}
  want |= {"shoulder_superior_force": mass_a * _G, "shoulder_internal_rotation": -_G * reach}
  want |= {"shoulder_abduction": abduction}
  for name in loads.NAMES:
    assert got[name] == pytest.approx(want[name], abs=1e-9), name
  # The forearm hanging down from the horizontal upper arm (90 deg of internal rotation): held up by a proximal force.
  got = _static(arm, np.deg2rad([0.0, 0.0, -90.0, 90.0, 0.0]))
  assert got["elbow_proximal_force"] == pytest.approx(mass_d * _G, abs=1e-9)
  assert got["elbow_anterior_force"] == pytest.approx(0.0, abs=1e-9)
  assert got["elbow_medial_force"] == pytest.approx(0.0, abs=1e-9)


def test_the_pitch_loads_the_elbow_in_varus_and_pulls_on_the_shoulder(arm, paper_x):
  """Table IV's pitch: the cocked arm's valgus load is met by a varus moment, and the arm's whip by a proximal force."""
  traj = pitchjax.simulate(arm, paper_x, loads=True)
  signed = np.asarray(traj.loads)
  peak = dict(zip(loads.NAMES, signed[np.argmax(np.abs(signed), axis=0), range(loads.SIZE)], strict=True))
  assert peak["elbow_varus"] > 0 and peak["shoulder_proximal_force"] > 0 and peak["elbow_proximal_force"] > 0


def test_a_window_closing_at_release_reads_no_load_after_it(arm):
  """docs/model.md: a window closing at the end is on through release; closing 0.1 ms before it, the step after it
  reads the load its torque's going leaves (the best known point under a varus limit of 90 N m: 38.6 N m, else 95)."""
  x = np.array(timings.as_array(timings.load(_DATA / "optimum_varus90_22944.json")), float)
  n_mtg = len(arm.mtgs)
  closing = n_mtg + np.flatnonzero(np.float32(x[n_mtg:]) == np.float32(paper.DURATION))
  assert closing.size == 2  # E_EXT and W_EXT stay on to the end (saved in float32: at the bound, in any precision)
  x[closing] = paper.DURATION
  earlier = x.copy()
  earlier[closing] -= 1e-4
  varus = loads.NAMES.index("elbow_varus")
  on, off = (float(np.asarray(pitchjax.simulate(arm, v, loads=True).load_peak)[:, varus].max()) for v in (x, earlier))
  assert on < 40 and off > 90


def test_loads_leave_the_trajectory_alone(arm, paper_x, random_x):
  """The search's program without loads, one that computes a limited load, and the trajectory's with them all: the
  same rollout (to float32 round-off: the programs fuse differently)."""
  x = np.concatenate([paper_x[None], random_x])
  plain = objective.Problem(arm).eval(x)
  limited = objective.Problem(arm, load_limits={"elbow_varus": 1e9}).eval(x)
  traj = pitchjax.simulate(arm, x, loads=True)
  assert float(np.abs(np.asarray(traj.load_peak)).max()) > 100  # the trajectory's program computed loads
  of_traj = jax.vmap(lambda p, t: objective.evaluate_trajectory(arm, p, t))(jax.numpy.asarray(x, traj.q.dtype), traj)
  for ev in (limited, of_traj):
    for name in ("ball_velocity", "rom", "torque"):
      np.testing.assert_allclose(getattr(ev, name), getattr(plain, name), rtol=1e-5, atol=1e-4, err_msg=name)
  assert pitchjax.simulate(arm, paper_x).loads is None


def test_a_load_limit_is_a_constraint_reported_apart(arm, paper_x):
  """Table IV's pitch under a varus limit below its peak: the excess is the load term's and walls the point."""
  x = np.repeat(paper_x[None], 3, axis=0)  # one batch shape for every evaluation below: one program each
  limited = objective.Problem(arm, load_limits={"elbow_varus": 100.0})
  _, traj = limited.rollout(paper_x[None])
  peak = float(np.max(traj.load_peak[0, :, loads.NAMES.index("elbow_varus")]))
  free, ev = objective.Problem(arm).eval(x), limited.eval(x)
  want = np.zeros(loads.SIZE)
  want[loads.NAMES.index("elbow_varus")] = peak - 100.0
  np.testing.assert_allclose(ev.load[0], want, atol=1e-3)
  assert float(ev.cost[0]) == pytest.approx(float(free.cost[0]) + peak - 100.0, rel=1e-5)  # the wall grows with it
  # Per-point limits in one batch: none, one above the peak, the tight one.
  rows = np.full((3, loads.SIZE), np.inf)
  rows[1:, loads.NAMES.index("elbow_varus")] = peak + 1.0, 100.0
  ev = limited.eval(x, load_limits=rows)
  np.testing.assert_allclose(ev.load.sum(axis=-1), [0.0, 0.0, peak - 100.0], atol=1e-3)
  # A limit on a component the problem does not compute is refused, not ignored.
  with pytest.raises(ValueError, match="limits elbow_varus only"):
    limited.eval(paper_x[None], load_limits=np.full(loads.SIZE, 500.0))
  with pytest.raises(ValueError, match="load limits for a problem made without them"):
    objective.Problem(arm).eval(paper_x[None], load_limits=rows)


@pytest.mark.parametrize(
  "limits, message",
  [({"elbow_valgus": 50.0}, "no load component 'elbow_valgus'"), ({"elbow_varus": -1.0}, "positive number")],
)
def test_bad_load_limits_are_refused(arm, limits, message):
  with pytest.raises(ValueError, match=message):
    objective.Problem(arm, load_limits=limits)
  with pytest.raises(ValueError, match=message):
    pitchjax.solve.Config(load_limits=limits)


@pytest.mark.parametrize(
  "args, message",
  [
    (["optimize", "--max-elbow-varus", "-3"], "positive number"),
    (["optimize", "--max-shoulder-force", "lots"], "invalid float"),
    (["tradeoff", "--component", "elbow_valgus"], "invalid choice"),
    (["tradeoff", "--limits", "40,x"], "comma-separated numbers"),
    (["tradeoff", "--limits", "40,-5"], "positive number"),
    (["tradeoff", "--levels", "1"], "at least 2 levels"),
    (["tradeoff", "--budget", "0"], "budget"),
    (["tradeoff", "--release", "knee=0:10"], "release limits name ['knee']"),
    (["tradeoff", "--release", "elbow=10"], "ANGLE=LO:HI"),
    (["loads", "/nonexistent.json"], "nonexistent.json"),
  ],
)
def test_cli_bad_load_input_is_one_line_and_exit_2(capsys, args, message):
  assert cli.main(args) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and message in err


def test_loads_command_prints_every_component_beside_the_literature(capsys):
  assert cli.main(["loads", "paper"]) == 2  # a result file or timings file, not the word
  capsys.readouterr()
  best = pathlib.Path(__file__).resolve().parent / "data" / "optimum_27149.json"
  assert cli.main(["loads", str(best)]) == 0
  text = capsys.readouterr().out
  assert all(name in text for name in loads.NAMES) and "Fleisig" in text


def test_the_front_reports_the_limits_whose_searches_alone_fell_short():
  def point(limit, vx, *searched):
    return studies.Point(limit, vx, limit, True, None, searched)

  # 60 N m: its two searches alone reached 23.0 and 22.5; warm-started from a neighbour's optimum, 24.1.
  points = [point(40.0, 24.0, 24.0), point(60.0, 24.1, 23.0, 22.5), point(np.inf, 27.0, 27.0)]
  front = studies.Front("elbow_varus", points)
  assert front.failures == [60.0] and front.hits == [1, 0, 1]
  assert studies.Front("elbow_varus", [point(40.0, 24.0, 24.0), point(np.inf, 27.0, 26.9995)]).failures == []
  assert studies.Front("elbow_varus", [point(40.0, 24.0, np.nan), point(np.inf, 27.0, 27.0)]).failures == [40.0]
  np.testing.assert_allclose(studies.levels(120.0, 40.0, 4), [40.0, 60.0, 80.0, 100.0])
  with pytest.raises(ValueError, match="seeds"):
    studies.tradeoff(None, seeds=0)


def _spent(alone):
  """A ``SideBySide`` of searches that spent their budget: each ends at ``alone(config)``'s v_x, its warm starts
  move nothing."""

  class Spent:
    def __init__(self, model, configs, progress=None):
      self.results = [
        types.SimpleNamespace(
          evaluation=types.SimpleNamespace(cost=-alone(c), **dict.fromkeys(objective.REPORT_TOLERANCE, np.zeros(1))),
          trajectory=types.SimpleNamespace(load_peak=np.full((2, len(loads.NAMES)), 50.0)),
          timings=np.zeros(14),
        )
        for c in configs
      ]

    def run(self):
      return list(self.results)

    def polish(self, starts, stage):
      return list(self.results)  # no rollout left: every search ends where it was

  return Spent


def _varus(config):
  return (config.load_limits or {}).get("elbow_varus")


def test_a_limit_whose_warm_start_the_budget_stopped_takes_the_tighter_optimum(monkeypatch):
  """Searches that spent their budget (their warm starts move nothing): a looser limit slower than a tighter one
  stands at the tighter optimum, which meets both limits, and says so."""
  alone = {60.0: 20.0, 90.0: 25.0, 120.0: 22.0, None: 24.0}  # v_x each limit's search ends at (None: no limit)
  monkeypatch.setattr(studies.solve, "SideBySide", _spent(lambda c: alone[_varus(c)]))
  front = studies.tradeoff(None, "elbow_varus", [60.0, 90.0, 120.0])
  assert [p.vx for p in front.points] == [20.0, 25.0, 25.0, 25.0]  # monotone
  assert [p.taken_from for p in front.points] == [None, None, 90.0, 90.0]
  assert front.points[2].result is front.points[1].result is front.points[3].result
  assert front.failures == [120.0, np.inf] and [p.alone for p in front.points] == [20.0, 25.0, 22.0, 24.0]


def test_fronts_side_by_side_are_each_made_monotone_on_their_own(monkeypatch):
  """Two fronts, one with an angle held at release: each its own searches, its own warm starts and its own
  tighter optima (the other's faster optimum, under another band, stands for none of its limits)."""
  alone = {
    None: {60.0: 20.0, 90.0: 25.0, 120.0: 22.0, None: 24.0},
    "held": {60.0: 26.0, 90.0: 17.0, 120.0: 23.0, None: 23.0},
  }
  monkeypatch.setattr(
    studies.solve, "SideBySide", _spent(lambda c: alone["held" if c.release_limits else None][_varus(c)])
  )
  free, held = pitchjax.solve.preset("default"), pitchjax.solve.preset("default", release_limits={"elbow": (0, 40)})
  fronts = studies.fronts(None, "elbow_varus", [60.0, 90.0, 120.0], [free, held])
  assert [p.vx for p in fronts[0].points] == [20.0, 25.0, 25.0, 25.0]
  assert [p.vx for p in fronts[1].points] == [26.0, 26.0, 26.0, 26.0]
  assert [p.taken_from for p in fronts[1].points] == [None, 60.0, 60.0, 60.0]
  assert [p.alone for p in fronts[1].points] == [26.0, 17.0, 23.0, 23.0]
  with pytest.raises(ValueError, match="at least one configuration"):
    studies.fronts(None, "elbow_varus", [60.0], [])


@pytest.mark.end_to_end
def test_tradeoff_runs_its_limits_side_by_side_and_writes_a_monotone_front(tmp_path, capsys):
  """A tiny front: each search respects its limit (feasible results peak under it), the front is monotone."""
  out = tmp_path / "front"
  args = ["tradeoff", "--limits", "60,90", "--out", str(out)]  # two limits: the warm starts have a tighter one
  tiny = pitchjax.solve.preset("matlab", swarm_size=8, max_iterations=3, initial_sample=16, penalty=0.3, budget=1000)
  with unittest.mock.patch.object(pitchjax.solve, "preset", lambda name, **kw: dataclasses.replace(tiny, **kw)):
    assert cli.main(args) == 0
  doc = json.loads((out / "front.json").read_text())
  assert [p["limit"] for p in doc["points"]] == [60.0, 90.0, None]
  vx = [p["ball_velocity"][0] if p["feasible"] else -np.inf for p in doc["points"]]
  assert vx == sorted(vx)  # monotone: a looser limit never slower
  for p in doc["points"]:
    warm = any(s["method"].startswith("warm start") for s in p["stages"])
    assert warm == (p["limit"] in doc["failures"])  # warm-started exactly where the search alone fell short
    if p["limit"] is not None:
      assert p["config"]["load_limits"] == {"elbow_varus": p["limit"]}
      if p["feasible"]:
        assert p["peak"] <= p["limit"] + objective.REPORT_TOLERANCE["load"]
  assert (out / "front.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
  assert "| limit on elbow_varus (N m) |" in (out / "front.md").read_text()
  assert not (out / "searches").exists()  # the front written, its checkpoints go
  # Stopped as the second limit's swarm ends (the unconstrained search's swarm and the first limit's done: the
  # pattern searches after them end at the budget, inside their unit), the same command goes on from the searches'
  # checkpoints and writes the same front.
  again = tmp_path / "again"
  finish, ended = pitchjax.search.run.Run.finish, []

  def stopped(self, name, points):
    if len(ended) == 2:
      raise KeyboardInterrupt
    ended.append(name)
    finish(self, name, points)

  capsys.readouterr()
  with unittest.mock.patch.object(pitchjax.solve, "preset", lambda name, **kw: dataclasses.replace(tiny, **kw)):
    with unittest.mock.patch.object(pitchjax.search.run.Run, "finish", stopped):
      assert cli.main([*args[:-1], str(again)]) == 130
    assert capsys.readouterr().err.strip().endswith(f"the same command goes on from {again / 'searches'}")
    assert len(list((again / "searches").glob("*.json"))) == 2 and not (again / "front.json").exists()
    assert cli.main([*args[:-1], str(again)]) == 0
  resumed = json.loads((again / "front.json").read_text())

  def path(d):
    return [(p["limit"], p["ball_velocity"], p["timings"], p["n_rollouts"]) for p in d["points"]]

  assert path(resumed) == path(doc)
  capsys.readouterr()
