"""Figures: labelled axes, the data they claim to show, and the rendered pitch."""

import ctypes.util

import matplotlib.pyplot as plt
import mujoco
import numpy as np
import pytest

import pitchjax
from pitchjax import flight, paper, plots, render, sensitivity
from pitchjax import model as model_lib


@pytest.fixture(scope="module")
def paper_traj(arm):
  return pitchjax.simulate(arm, pitchjax.paper_timings(), loads=True)


def test_joint_angles_a_panel_per_dof_with_the_rom(paper_traj):
  fig = plots.joint_angles(paper_traj)
  assert len(fig.axes) == len(model_lib.PAPER.joints)
  for j, ax in enumerate(fig.axes):
    (line,) = ax.get_lines()
    np.testing.assert_allclose(line.get_ydata(), np.rad2deg(np.asarray(paper_traj.q[:, j])), rtol=1e-6)
    assert "deg" in ax.get_ylabel()
    lo, hi = paper.ROM_DEG[j]
    bottom, top = ax.get_ylim()
    assert bottom < lo and top > hi  # both limits of motion in view
  assert fig.axes[-1].get_xlabel().endswith("(ms)")
  plt.close(fig)


def test_normalized_angles_are_percentages(paper_traj):
  fig = plots.normalized_angles(paper_traj)
  for ax in fig.axes:
    x, y = ax.get_lines()[0].get_data()
    assert x[0] == 0 and x[-1] == pytest.approx(100)
    assert np.abs(y).max() == pytest.approx(100)
  plt.close(fig)


def test_net_torques_show_each_steps_peak_under_the_limit(paper_traj):
  fig = plots.net_torques(paper_traj)
  t_max = (paper.T_MAX_TRUNK, paper.T_MAX_SHOULDER, paper.T_MAX_SHOULDER, paper.T_MAX_ELBOW, paper.T_MAX_WRIST)
  assert len(fig.axes) == len(model_lib.PAPER.joints)
  for j, ax in enumerate(fig.axes):
    (stairs,) = [p for p in ax.patches if hasattr(p, "get_data")]
    np.testing.assert_allclose(stairs.get_data().values, np.asarray(paper_traj.mtg_peak[:, j]), rtol=1e-6)
    np.testing.assert_allclose(stairs.get_data().edges, 1e3 * np.asarray(paper_traj.time), rtol=1e-6)
    (limit,) = ax.get_lines()
    assert limit.get_ydata()[0] == t_max[j]
    assert ax.get_ylim()[1] > max(t_max[j], float(paper_traj.mtg_peak[:, j].max()))
  plt.close(fig)


def test_activation_chart_bars_span_t_on_to_t_off():
  t = pitchjax.paper_timings()
  fig = plots.activation_chart(t)
  (ax,) = fig.axes
  assert [label.get_text() for label in ax.get_yticklabels()] == list(model_lib.PAPER.mtgs)
  bars = ax.patches
  np.testing.assert_allclose([b.get_x() for b in bars], 1e3 * np.asarray(t.t_on), atol=1e-9)
  np.testing.assert_allclose([b.get_width() for b in bars], 1e3 * (np.asarray(t.t_off) - t.t_on), atol=1e-9)
  assert ax.yaxis_inverted()  # proximal (MAR) at the top
  assert any(text.get_text() == "off" for text in ax.texts)  # E_FLX is off in Table IV
  plt.close(fig)


def test_the_flight_is_drawn_from_behind_the_catcher_with_the_zone_and_from_the_side(arm, paper_traj):
  pitch = flight.pitch(arm, paper_traj)
  fig = plots.flight(pitch)
  back, side = fig.axes
  path = np.asarray(pitch.flight.pos)
  x, y = back.get_lines()[0].get_data()
  np.testing.assert_allclose(x, -path[:, 2], rtol=1e-6)  # the catcher's right is the model's -z
  np.testing.assert_allclose(y, path[:, 1] + flight.FIELD.mound, rtol=1e-6)
  (zone,) = [p for p in back.patches if isinstance(p, plt.Rectangle)]
  assert zone.get_height() == pytest.approx(flight.FIELD.zone[1] - flight.FIELD.zone[0])
  assert "outside the zone" in fig._suptitle.get_text() and "rubber" in side.get_xlabel()
  plt.close(fig)


def test_save_all_writes_every_figure(tmp_path, paper_traj, arm):
  history = [("pso", 0, 1e3, 10, 0.5), ("pso", 1, -10.0, 20, 1.0), ("patternsearch", 1, -12.0, 48, 1.5)]
  sens = sensitivity.Sensitivity(speed=np.linspace(-1, 1, 14), vx=np.linspace(1, -1, 14))
  pitch = flight.pitch(arm, paper_traj)
  paths = plots.save_all(tmp_path, paper_traj, pitchjax.paper_timings(), history, sens, pitch=pitch)
  assert [p.stem for p in paths] == list(plots.FIGURES)
  for p in paths:
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_render_stick_figure_moves(arm, paper_traj):
  frames = render.render(arm, paper_traj, frames=3, backend="matplotlib", width=320, height=240)
  assert frames.backend == "matplotlib" and frames.images.shape == (3, 240, 320, 3)
  assert frames.time[0] == 0 and frames.time[-1] == pytest.approx(paper.DURATION)
  assert np.abs(frames.images[0].astype(int) - frames.images[-1]).sum() > 0


@pytest.mark.skipif(ctypes.util.find_library("EGL") is None, reason="no libEGL (the README says what to install)")
def test_render_gl_traces_the_ball(arm, paper_traj, tmp_path):
  frames = render.render(arm, paper_traj, frames=4, width=320, height=240)
  assert frames.backend in ("egl", "osmesa")
  # The trace's orange appears once the ball has moved, and not before.
  orange = [np.sum((f[..., 0] > 200) & (f[..., 1] > 90) & (f[..., 1] < 170) & (f[..., 2] < 80)) for f in frames.images]
  assert orange[0] == 0 and orange[-1] > 20  # a line 3 pixels wide, about 130 pixels at this size
  render.save(frames, tmp_path / "pitch.png")
  assert (tmp_path / "pitch.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
  with pytest.raises(ValueError, match="camera"):
    render.render(arm, paper_traj, camera="top")


@pytest.fixture(scope="module")
def fastball(arm, paper_traj):
  """A pitch that stays in the air to the zone, where the ground would hide the paper's, which dives into it: from
  the paper's release point at 38 m/s toward the plate, aimed (drag aside) at the middle of the zone, no spin."""
  mass, radius, gravity = flight.ball_constants(arm)
  pos, field = np.asarray(paper_traj.ball_pos[-1]), flight.FIELD
  t = (field.plate_x - pos[0]) / 38.0
  middle = sum(field.zone) / 2 - field.mound
  ball = flight.Ball(pos, np.array([38.0, (middle - pos[1]) / t + gravity * t / 2, -pos[2] / t], pos.dtype), 0 * pos)
  path = flight.to_plate(ball, mass, radius, gravity)
  return flight.Pitch(ball, path, path, radius, field)


@pytest.mark.parametrize("backend", ["matplotlib", None])
def test_render_follows_the_flight_to_the_plate(arm, paper_traj, fastball, backend):
  if backend is None and ctypes.util.find_library("EGL") is None:
    pytest.skip("no libEGL (the README says what to install)")
  frames = render.render(
    arm, paper_traj, frames=2, backend=backend, width=320, height=240, pitch=fastball, flight_frames=2
  )
  assert frames.images.shape[0] == 4 and np.all(np.diff(frames.time) > 0)
  assert frames.time[-1] == pytest.approx(paper.DURATION + float(fastball.flight.time[-1]), rel=1e-6)  # at the plate
  orange = [np.sum((f[..., 0] > 200) & (f[..., 1] > 90) & (f[..., 1] < 170) & (f[..., 2] < 80)) for f in frames.images]
  assert orange[-1] > orange[-2] > 0  # the flight's path grows to the plate
  with pytest.raises(ValueError, match="flight_frames"):
    render.render(arm, paper_traj, backend="matplotlib", pitch=fastball, flight_frames=0)


@pytest.mark.skipif(ctypes.util.find_library("EGL") is None, reason="no libEGL (the README says what to install)")
def test_render_draws_the_field_and_the_crossing_from_behind_the_plate(arm, paper_traj, fastball):
  frames = render.render(arm, paper_traj, frames=2, width=320, height=240, pitch=fastball, flight_frames=1)
  r, g, b = np.moveaxis(frames.images.astype(int), -1, 0)
  assert np.all((b[:, 0] > r[:, 0] + 40) & (r[:, 0] > 80))  # a sky on top of every frame
  assert np.all((g[-1, -1] > r[-1, -1] + 30) & (g[-1, -1] > b[-1, -1] + 30))  # grass in front of the plate
  assert np.mean(frames.images.max(axis=-1) < 30) < 1e-3  # no black void anywhere
  # The last frame looks along the flight, from behind the plate: the zone is a rectangle 17 in wide and about
  # 24 in tall (the side of the field saw it edge on, a vertical line).
  rows, cols = np.nonzero((b[-1] > 200) & (r[-1] < 70) & (g[-1] > 115) & (g[-1] < 140))  # not the shirt's blue
  assert 0.5 < np.ptp(cols) / np.ptp(rows) < 1.0


def test_behind_plate_holds_the_pitcher_and_the_flight_above_the_ground(arm, paper_traj, fastball):
  field, aspect = flight.FIELD, 4 / 3
  path = np.asarray(fastball.flight.pos)
  buried = path[-1] - [0.0, 5.0, 0.0]  # below the plate's ground: hidden, so not framed
  view = render._behind_plate(arm.mj_model, paper_traj.q[-1], np.concatenate([path, [buried]]), field, aspect)
  assert view.eye[0] > field.plate_x + field.plate_width and view.eye[2] == 0  # behind the plate, on its line
  assert view.forward[0] < -0.95  # looking toward the pitcher
  tan = np.tan(np.deg2rad(view.fovy) / 2)

  def in_view(p):
    to = p - view.eye
    depth = to @ view.forward
    right = np.cross(view.forward, view.up)
    return np.all((np.abs(to @ view.up) <= tan * depth) & (np.abs(to @ right) <= aspect * tan * depth))

  m, d = arm.mj_model, mujoco.MjData(arm.mj_model)
  d.qpos[:] = paper_traj.q[-1]
  mujoco.mj_kinematics(m, d)
  assert in_view(path) and in_view(d.xpos[1:]) and not in_view(buried[None])


def test_field_is_drawn_to_the_rules():
  inch, foot = 0.0254, 0.3048
  lines, solids = render._field(flight.FIELD)
  (ground, mound, rubber, *plate) = solids
  face = min(a[1] for a, _, _ in lines)
  edges = [(a, b) for a, b, _ in lines if a[1] == b[1] == face]  # home plate's, on its top (the zone's stand above)
  back = max(p[0] for e in edges for p in e)  # the plate's back point
  # Home plate (rule 2.02): 17 in across the front, 8.5 in down each side, two 12 in edges to a point.
  lengths = sorted(np.linalg.norm(a - b) / inch for a, b in edges)
  np.testing.assert_allclose(lengths, [8.5, 8.5, 12.02, 12.02, 17.0], atol=0.02)  # Field's 0.432 m for 17 in
  # The pitcher's plate (rule 2.04): 24 by 6 in, its front edge 60 ft 6 in from the plate's back point.
  (_, size, pos, _, _) = rubber
  np.testing.assert_allclose(2 * np.array(size)[[2, 0]] / inch, [24, 6])
  assert back - (pos[0] + size[0]) == pytest.approx(60.5 * foot, abs=2e-3)  # Field's 18.01 m is to the cm
  # The mound (rule 2.01): 18 ft across, its centre 59 ft from the plate's back point, 10 in above the plate.
  (kind, size, pos, _, _) = mound
  assert kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID and 2 * size[0] == pytest.approx(18 * foot)
  assert back - pos[0] == pytest.approx(59 * foot, abs=2e-3)
  assert pos[1] + size[1] - (ground[2][1] + ground[1][1]) == pytest.approx(10 * inch)
  assert ground[2][0] - ground[1][0] < pos[0] - size[0] and back < ground[2][0] + ground[1][0]  # ground to beyond both


def test_tornado_ranks_the_largest_on_top():
  s = sensitivity.ParameterSensitivity(
    names=("a", "b", "c"),
    fixed=np.array([0.01, -0.05, 0.02]),
    optimum=np.array([0.01, -0.04, 0.03]),
    active=(),
    multipliers=np.zeros(0),
    residual=0.0,
    vx=27.0,
  )
  ax = plots.tornado(s, top=2).axes[0]
  assert [t.get_text() for t in ax.get_yticklabels()] == ["b", "c"]  # |-0.05|, then max(0.02, 0.03)
  fixed, optimum = ax.containers
  assert [bar.get_width() for bar in fixed] == [-0.05, 0.02] and [bar.get_width() for bar in optimum] == [-0.04, 0.03]


def test_sweep_draws_each_column_against_the_sorted_x():
  rows = [{"name": n, "duration": d, "vx": v} for n, d, v in (("b", "0.07", "3"), ("a", "0.05", "1"))]
  fig = plots.sweep(rows, "duration", [("v_x", ["vx"])], "t", "duration (s)", marks=[(0.06, "paper")])
  (line,) = [ln for ln in fig.axes[0].get_lines() if ln.get_marker() == "o"]
  assert list(line.get_xdata()) == [0.05, 0.07] and list(line.get_ydata()) == [1.0, 3.0]
