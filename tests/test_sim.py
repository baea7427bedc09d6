"""The MJCF's conventions, the rollout (the default chain dynamics) against MuJoCo C, and its JAX hygiene."""

import os
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import pitchjax
from pitchjax import devices, model, paper, reference, sim

# MJX and MuJoCo C in float64 do the same arithmetic in a different order; over
# a rollout the difference stays at round-off, so 1e-9 (rad, m/s) leaves 1e6
# times the observed 1e-15 and still catches any difference in the physics.
_PARITY_TOL_64 = 1e-9
# In float32 (7 digits) round-off grows through the 120 steps of a pitch: 1e-3
# relative in ball velocity and 1e-3 rad in angles, a tenth of the accuracy the
# convergence study asks of the step.
_PARITY_TOL_32 = 1e-3
# Batched and unbatched runs may vectorise differently: float32 round-off, which
# the dynamics amplify to about 1e-6 of each field's largest magnitude; 1e-5 of it.
_BATCH_TOL = 1e-5
# float32 round-off of an activation near 1.
_ROUND_OFF = 1e-6
# What issue 18 asks of the constraints' reading against continuous time: the
# peak net MTG torque within 1 N m, each joint's extremes within 0.1 deg (the
# rollout's accuracy); measured 0.2 N m and 0.01 deg.
_PEAK_TOL_NM = 1.0
_PEAK_TOL_DEG = 0.1
_FINE_DT = 1e-5  # s: RK4 there is within 1e-3 N m of half of it
# The best known optimum while the torque was read on the regular 0.5 ms grid (H200, 64 swarms, seed 4).
_OLD_BEST = pitchjax.timings.as_array(
  pitchjax.timings.load(pathlib.Path(__file__).parents[1] / "benchmarks/results/best_known_regular_grid.json")
)


def _body_frame(m, d, name):
  i = m.body(name).id
  return d.xpos[i].copy(), d.xmat[i].reshape(3, 3).copy()


def _posed(q):
  m = pitchjax.load_model().mj_model
  d = mujoco.MjData(m)
  d.qpos[:] = q
  mujoco.mj_kinematics(m, d)
  return m, d


def test_neutral_pose():
  # q = 0: humerus horizontal along +z, arm straight, palm down.
  m, d = _posed(np.zeros(5))
  shoulder, _ = _body_frame(m, d, "upper_arm")
  elbow, _ = _body_frame(m, d, "forearm")
  wrist, hand = _body_frame(m, d, "hand")
  np.testing.assert_allclose((elbow - shoulder) / np.linalg.norm(elbow - shoulder), [0, 0, 1], atol=1e-12)
  np.testing.assert_allclose((wrist - elbow) / np.linalg.norm(wrist - elbow), [0, 0, 1], atol=1e-12)
  np.testing.assert_allclose(hand @ [0, -1, 0], [0, -1, 0], atol=1e-12)  # palm normal


@pytest.mark.parametrize(
  "joint, body, toward",
  [
    ("trunk_rotation", "upper_arm", [1, 0, 0]),  # MAR brings the throwing shoulder toward the batter
    ("shoulder_horizontal", "forearm", [1, 0, 0]),  # H.FLX brings the elbow forward
    ("elbow", "hand", [1, 0, 0]),  # flexion carries the forearm from +z toward +x
    ("wrist", "ball", [0, 1, 0]),  # extension moves the hand away from the palm (-y)
  ],
)
def test_positive_directions(joint, body, toward):
  m, d0 = _posed(np.zeros(5))
  p0, _ = _body_frame(m, d0, body)
  q = np.zeros(5)
  q[model.PAPER.joints.index(joint)] = 1e-3
  m, d1 = _posed(q)
  p1, _ = _body_frame(m, d1, body)
  assert np.dot(p1 - p0, toward) > 0.9 * np.linalg.norm(p1 - p0)


def test_external_rotation_lifts_the_forearm():
  # With the elbow at 90 deg the forearm points to +x; ER turns it up (+y).
  q = np.array([0, 0, 0, np.pi / 2, 0])
  m, d = _posed(q)
  elbow, _ = _body_frame(m, d, "forearm")
  wrist, _ = _body_frame(m, d, "hand")
  np.testing.assert_allclose((wrist - elbow) / np.linalg.norm(wrist - elbow), [1, 0, 0], atol=1e-12)
  q[2] = 1e-3
  m, d = _posed(q)
  assert _body_frame(m, d, "hand")[0][1] > wrist[1] + 1e-4


def test_initial_state_is_table_ii_and_the_cocked_arm(arm, paper_x):
  traj = pitchjax.simulate(arm, paper_x)
  np.testing.assert_allclose(np.rad2deg(traj.q[0]), paper.Q0_DEG, atol=1e-4)
  np.testing.assert_allclose(np.rad2deg(traj.qdot[0]), paper.QDOT0_DEG, atol=1e-3)
  m, d = _posed(arm.q0)
  np.testing.assert_array_equal(arm.q0, np.deg2rad(paper.Q0_DEG))
  shoulder, _ = _body_frame(m, d, "upper_arm")
  elbow, _ = _body_frame(m, d, "forearm")
  wrist, hand = _body_frame(m, d, "hand")
  humerus = elbow - shoulder
  assert abs(humerus[1]) < 1e-12 and humerus[0] < 0 and humerus[2] > 0  # horizontal, back, lateral
  forearm = wrist - elbow
  assert forearm[0] < 0 and forearm[1] > 0  # back and up
  assert wrist[0] < shoulder[0]  # behind the shoulder
  assert (hand @ [0, -1, 0])[1] > 0.9  # palm (and ball) facing up


def test_ball_is_the_table_i_sphere(arm):
  m = arm.mj_model
  ball = m.body("ball").id
  np.testing.assert_allclose(m.body_inertia[ball], 0.4 * m.body_mass[ball] * m.geom("ball").size[0] ** 2, rtol=0.01)


@pytest.mark.parametrize("integrator, n_steps", [("euler", 600), ("rk4", 120)])
def test_rollout_matches_mujoco_c_float64(x64, integrator, n_steps, random_x, paper_x):
  arm64 = pitchjax.load_model()
  # Table IV's timings switch on grid points (zero-length steps) and two MTGs at 0.
  for x in (random_x[0], paper_x):
    ref = reference.rollout(arm64, x, n_steps, paper.DURATION / n_steps, integrator)
    traj = pitchjax.simulate(arm64, x, integrator=integrator, dt=paper.DURATION / n_steps)
    np.testing.assert_allclose(traj.time, ref.time, atol=1e-15)
    np.testing.assert_allclose(traj.q, ref.q, atol=_PARITY_TOL_64)
    np.testing.assert_allclose(traj.qdot, ref.qdot, atol=_PARITY_TOL_64 * 100)  # rad/s run ~100x rad
    np.testing.assert_allclose(traj.ball_vel[-1], ref.ball_vel, atol=_PARITY_TOL_64)
    np.testing.assert_allclose(traj.mtg_peak, ref.mtg_peak, atol=_PARITY_TOL_64 * 1e3)  # N m run ~1e3x rad


def test_rollout_default_precision_matches_mujoco_c(arm, paper_x):
  n_steps = int(round(paper.DURATION / sim.DEFAULT_DT))
  ref = reference.rollout(arm, paper_x, n_steps, sim.DEFAULT_DT, sim.DEFAULT_INTEGRATOR)
  traj = pitchjax.simulate(arm, paper_x)
  np.testing.assert_allclose(traj.q[-1], ref.q[-1], atol=_PARITY_TOL_32)
  np.testing.assert_allclose(traj.ball_vel[-1], ref.ball_vel, rtol=_PARITY_TOL_32, atol=_PARITY_TOL_32)


def test_steps_start_at_every_switch(paper_x, random_x):
  n = 120
  for x in (paper_x, random_x[0], np.r_[paper_x[:7], paper_x[7:] + 0.05]):  # the last: t_off past the end
    x = x.astype(np.float32)  # the rollout's precision, as the rollout has it
    grid, active = (np.asarray(a) for a in sim.time_grid(jnp.asarray(x), n, paper.DURATION))
    assert grid.shape == (n + 15,) and grid[0] == 0 and grid[-1] == pytest.approx(paper.DURATION)
    assert active.shape == (n + 14, 7) and np.all(np.isin(active, (0, 1)))
    assert np.all(np.diff(grid) >= 0)
    assert np.all(np.isin(np.clip(x, 0, paper.DURATION), grid))
    # Each step's box is the paper's law at its midpoint, to within the nanosecond edge the law has left
    # there: e^(-h / 2 tau) for a step of length h from a switch.
    h = np.diff(grid)
    law = np.asarray(pitchjax.mtg.activation(grid[:-1, None] + h[:, None] / 2, x[:7], x[7:]))
    assert np.all(np.abs(active - law) <= np.exp(-0.5 * h / paper.T_DEACT)[:, None] + _ROUND_OFF)
    assert np.any(active[h > 0] == 1)


@pytest.mark.parametrize("name", ["best_known_on_the_regular_grid", "random"])
def test_peaks_match_a_fine_mujoco_c_rollout(arm, random_x, name):
  # The default rollout (134 steps) against MuJoCo C at 1e-5 s (6014 steps), where RK4 has
  # converged: the peak net MTG torque at each joint and each joint's range of motion.
  x = _OLD_BEST if name != "random" else random_x[1]
  n_fine = int(round(paper.DURATION / _FINE_DT))
  ref = reference.rollout(arm, x, n_fine, paper.DURATION / n_fine, "rk4")
  traj = pitchjax.simulate(arm, x)
  np.testing.assert_allclose(np.max(traj.mtg_peak, axis=0), ref.mtg_peak.max(axis=0), atol=_PEAK_TOL_NM)
  q, q_ref = np.rad2deg(traj.q), np.rad2deg(ref.q)
  np.testing.assert_allclose(q.max(axis=0), q_ref.max(axis=0), atol=_PEAK_TOL_DEG)
  np.testing.assert_allclose(q.min(axis=0), q_ref.min(axis=0), atol=_PEAK_TOL_DEG)
  if name != "random":  # the optimum of the 0.5 ms grid breaks shoulder rotation's limit (160 N m) by 29 N m
    assert ref.mtg_peak[:, 2].max() > paper.T_MAX_SHOULDER + 20


def test_batched_equals_unbatched(arm, random_x):
  batched = pitchjax.simulate(arm, random_x.reshape(3, 1, 14))
  for i, x in enumerate(random_x):
    single = pitchjax.simulate(arm, x)
    for a, b in zip(jax.tree.leaves(batched), jax.tree.leaves(single), strict=True):
      assert a.shape[:2] == (3, 1) and a.shape[2:] == b.shape
      np.testing.assert_allclose(a[i, 0], b, rtol=0, atol=_BATCH_TOL * np.max(np.abs(b)))


def test_timings_pytree_equals_array(arm, paper_x):
  a = pitchjax.simulate(arm, paper_x).ball_vel[-1]
  b = pitchjax.simulate(arm, pitchjax.paper_timings()).ball_vel[-1]
  np.testing.assert_array_equal(a, b)


def test_no_recompilation_for_new_values(arm, paper_x, random_x):
  pitchjax.simulate(arm, paper_x)
  fn = sim.trajectories(arm, *sim.steps(paper.DURATION, sim.DEFAULT_DT), sim.DEFAULT_INTEGRATOR)
  before = fn._cache_size()
  for x in random_x:
    pitchjax.simulate(arm, x, width=1e-4)
  assert fn._cache_size() == before


def test_trajectory_shapes_and_duration(arm, paper_x):
  traj = pitchjax.simulate(arm, paper_x, duration=0.03)
  n = int(round(0.03 / sim.DEFAULT_DT)) + 14  # a step from every switch
  assert traj.time.shape == (n + 1,) and float(traj.time[-1]) == pytest.approx(0.03)
  assert traj.q.shape == traj.qdot.shape == (n + 1, 5)
  assert traj.ball_pos.shape == traj.ball_vel.shape == (n + 1, 3)
  assert traj.mtg_torque.shape == (n, 7) and traj.joint_torque.shape == traj.mtg_peak.shape == (n, 5)


def test_joint_torque_is_mtg_plus_passive(x64, random_x):
  # Euler evaluates the torque once per step, at the step's start.
  arm64 = pitchjax.load_model()
  traj = pitchjax.simulate(arm64, random_x[0], integrator="euler", dt=1e-4)
  passive = jax.vmap(lambda q, v: pitchjax.mtg.passive_torque(q, v, *arm64.params.passive.T))(
    traj.q[:-1], traj.qdot[:-1]
  )
  net = traj.mtg_torque @ arm64.params.mtg_to_joint.T
  np.testing.assert_allclose(traj.joint_torque, net + passive, atol=1e-9)
  np.testing.assert_allclose(traj.mtg_peak, np.abs(net), atol=1e-9)  # its one evaluation is its peak


def test_ball_velocity_is_derivative_of_position(x64, paper_x):
  arm64 = pitchjax.load_model()
  traj = pitchjax.simulate(arm64, paper_x, dt=paper.DURATION / 480)
  # Differences of the sampled position, second order in the steps (at most 1.25e-4 s;
  # the boundaries are uneven).  A switch on a grid point makes a step of length 0, or
  # of round-off (Table IV's timings in float64 sit on this grid): left out.
  t = np.asarray(traj.time)
  i = np.flatnonzero(np.concatenate([[True], np.diff(t) > 1e-9]))
  fd = np.gradient(np.asarray(traj.ball_pos)[i], t[i], axis=0)
  np.testing.assert_allclose(traj.ball_vel[i][1:-1], fd[1:-1], atol=0.05)


@pytest.mark.parametrize("mtg_index", [0, 2, 4])
def test_smooth_in_timings_across_grid_points(x64, paper_x, mtg_index):
  # Moving a t_on across a point of the regular grid moves a step boundary, not the
  # ball in a jump: equal shifts move it by nearly equal amounts on both sides.
  arm64 = pitchjax.load_model()
  dt = sim.DEFAULT_DT
  shifts = np.array([-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3]) * dt
  x = np.repeat(paper_x[None], len(shifts), axis=0)
  x[:, mtg_index] = np.round(paper_x[mtg_index] / dt) * dt + shifts
  vx = np.asarray(pitchjax.simulate(arm64, x).ball_vel[:, -1, 0])
  steps = np.diff(vx)
  assert np.all(np.abs(steps) > 1e-4)  # it moves ...
  np.testing.assert_allclose(steps, steps[0], rtol=0.01)  # ... smoothly (measured: within 0.3 %)


@pytest.mark.parametrize(
  "timings, message",
  [
    (np.zeros(13), "14 numbers"),
    (np.full(14, np.nan), "finite"),
    (-np.ones(14), ">= 0"),
    (np.r_[np.full(7, 0.02), np.full(7, 0.01)], "t_on > t_off for MTG MAR"),
  ],
)
def test_bad_timings_raise(arm, timings, message):
  with pytest.raises(ValueError, match=message):
    pitchjax.simulate(arm, timings)


def test_random_timings_are_valid_pairs():
  x = pitchjax.timings.random_valid(0, 50)
  assert x.shape == (50, 14)
  t = pitchjax.timings.split(x)
  assert np.all(t.t_on <= t.t_off) and np.all(x >= 0) and np.all(x <= paper.DURATION)
  # from_pairs keeps each MTG's two times, in order; it does not pair times across MTGs.
  pairs = np.random.default_rng(1).uniform(size=(4, 2, 7))
  t = pitchjax.timings.split(pitchjax.timings.from_pairs(pairs))
  np.testing.assert_array_equal(t.t_on, pairs.min(axis=1))
  np.testing.assert_array_equal(t.t_off, pairs.max(axis=1))
  pitchjax.timings.validate(x, model.PAPER.mtgs)  # raises on any bad vector


@pytest.mark.parametrize(
  "kwargs, message",
  [
    ({"integrator": "midpoint"}, "integrator"),
    ({"dt": 0.0}, "dt"),
    ({"duration": -1.0}, "duration"),
    ({"width": float("nan")}, "width"),
  ],
)
def test_bad_options_raise(arm, paper_x, kwargs, message):
  with pytest.raises(ValueError, match=message):
    pitchjax.simulate(arm, paper_x, **kwargs)


def test_load_model_errors(tmp_path):
  with pytest.raises(ValueError, match="no MJCF file"):
    pitchjax.load_model(path=tmp_path / "missing.xml")
  bad = tmp_path / "bad.xml"
  bad.write_text("<mujoco><worldbody><body><joint name='j'/><geom size='0.1'/></body></worldbody></mujoco>")
  with pytest.raises(ValueError, match="expected hinge joints"):
    pitchjax.load_model(path=bad)


_PAIR = '<contact><pair geom1="head" geom2="hand"/></contact>'
_COLLIDE = ('<geom contype="0" conaffinity="0"', '<geom contype="1" conaffinity="1"')


@pytest.mark.parametrize(
  "edits, refused",
  [
    ([('<joint type="hinge" damping="0"', '<joint type="hinge" damping="0.5"')], "joint damping"),
    ([_COLLIDE], None),  # colliding geoms, but contacts disabled
    ([_COLLIDE, ('<flag contact="disable"/>', "")], "contacts"),
    ([("</worldbody>", '</worldbody><actuator><motor joint="elbow"/></actuator>')], "actuators"),
    ([('<flag contact="disable"/>', ""), ("</worldbody>", f"</worldbody>{_PAIR}")], "contacts"),  # an explicit pair
    ([('<body name="forearm"', '<body gravcomp="1" name="forearm"')], "gravity compensation"),
    ([('gravity="0 -9.81 0"', 'gravity="0 -9.81 0" density="1.2"')], "fluid forces"),
    ([('<joint name="elbow" axis="0 1 0"/>', '<joint name="elbow" axis="0 1 0" range="0 2"/>')], "joint limits"),
  ],
)
def test_load_model_refuses_what_the_dynamics_leave_out(tmp_path, edits, refused):
  # sim._forward skips actuation, constraints and passive forces: an MJCF that has any is refused.
  text = model.default_path(model.PAPER.asset).read_text()
  for old, new in edits:
    assert old in text
    text = text.replace(old, new)
  path = tmp_path / "arm.xml"
  path.write_text(text)
  if refused is None:
    pitchjax.load_model(path=path)
  else:
    with pytest.raises(ValueError, match=f"leave out {refused}"):
      pitchjax.load_model(path=path)


@pytest.mark.float64  # its two processes in float64: the float64 pass alone runs it (.ci/run)
def test_results_do_not_depend_on_device_count(tmp_path, random_x):
  # A batch split over 3 host devices gives what one device gives, to round-off.
  np.save(tmp_path / "x.npy", random_x)
  script = (
    "import sys, jax, numpy as np, pitchjax;"
    "x = np.load(sys.argv[1]);"
    "v = pitchjax.simulate(pitchjax.load_model(), x).ball_vel[:, -1];"
    "np.save(sys.argv[2], np.asarray(v)); print(jax.device_count())"
  )
  out = {}
  for n in (1, 3):
    env = {**os.environ, "XLA_FLAGS": f"--xla_force_host_platform_device_count={n}", "JAX_ENABLE_X64": "1"}
    run = subprocess.run(
      [sys.executable, "-c", script, str(tmp_path / "x.npy"), str(tmp_path / f"v{n}.npy")],
      env=env,
      capture_output=True,
      text=True,
      check=True,
    )
    assert run.stdout.split()[-1] == str(n)
    out[n] = np.load(tmp_path / f"v{n}.npy")
  np.testing.assert_allclose(out[3], out[1], rtol=0, atol=_BATCH_TOL * np.max(np.abs(out[1])))


def test_pitchjax_sets_host_devices_and_the_collectives_limit_unless_the_user_has():
  # One CPU device per core, and XLA's collective limit raised (devices._COLLECTIVE_TIMEOUT): its default 40 s aborts
  # a process whose device threads a loaded machine starves; a user's own settings are kept.
  script = "import os, jax, pitchjax; print(jax.device_count()); print(os.environ['XLA_FLAGS'])"
  env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
  mine = "--xla_force_host_platform_device_count=1 --xla_cpu_collective_call_terminate_timeout_seconds=60"
  for flags, count, limit in ((None, devices.available_cores(), 600), (mine, 1, 60)):
    run = subprocess.run(
      [sys.executable, "-c", script],
      env=env if flags is None else {**env, "XLA_FLAGS": flags},
      capture_output=True,
      text=True,
      check=True,
    )
    n, xla_flags = run.stdout.splitlines()[-2:]
    assert int(n) == count
    assert f"--xla_cpu_collective_call_terminate_timeout_seconds={limit}" in xla_flags.split()


def test_shard_pads_to_a_few_sizes_and_unpad_cuts_back():
  x = jnp.arange(6.0).reshape(3, 2)
  padded, b = devices.shard(x)
  assert b == 3 and padded.shape[0] == devices.padded_size(3) == jax.device_count() * devices.MIN_BATCH["cpu"]
  np.testing.assert_array_equal(devices.unpad({"x": padded}, b)["x"], x)
  np.testing.assert_array_equal(padded[b:], np.repeat(x[-1:], padded.shape[0] - b, axis=0))
  tree = {"x": x}
  assert devices.unpad(tree, 3) is tree  # nothing was added: nothing to cut
  sizes = [devices.padded_size(b) for b in range(1, 5000)]
  assert all(
    s % jax.device_count() == 0 and b <= s <= max(1.25 * b, devices.padded_size(1)) for b, s in enumerate(sizes, 1)
  )
  assert sizes == sorted(sizes) and len(set(sizes)) <= 4 * 10 + 1  # four an octave from 8 to 8192


@pytest.mark.skipif(jax.device_count() < 2, reason="one device: nothing is sharded")
def test_a_simulated_trajectory_lives_on_one_device(arm, random_x):
  # Computed sharded over the host's devices, it comes back to one: eager operations on it are then no programs
  # of every device with collectives, a stream of which deadlocked XLA's CPU collectives (docs/speed.md).
  traj = sim.simulate(arm, random_x, loads=True)
  assert all(len(leaf.devices()) == 1 for leaf in jax.tree.leaves(traj))
  traced = jax.jit(lambda x: sim.simulate(arm, x, validate=False).ball_vel[..., -1, 0])(random_x)
  np.testing.assert_allclose(traced, traj.ball_vel[..., -1, 0], rtol=1e-6)  # and traced, it is simulated the same


def test_package_import_asks_for_one_host_device_per_core():
  run = subprocess.run(
    [sys.executable, "-c", "import os, jax, pitchjax; print(jax.device_count(), len(os.sched_getaffinity(0)))"],
    env={k: v for k, v in os.environ.items() if k != "XLA_FLAGS"},
    capture_output=True,
    text=True,
    check=True,
  )
  devices, cores = run.stdout.split()
  assert devices == cores
