"""The pitch as pictures: MuJoCo's offscreen renderer, or a matplotlib stick figure where no GL is.

``render`` poses the MJCF at each sampled state of a trajectory and draws it
with the ball's path so far traced behind it, as the paper's Fig. 3 shows it;
given the pitch's flight (``pitchjax.flight.pitch``), more frames follow the
ball from release to the plate, seen from the side of the field, with the
plate and the strike zone drawn.
The GL backends are MuJoCo's headless contexts, tried in this order: the one
``MUJOCO_GL`` names (``egl`` or ``osmesa``), then ``egl``, then ``osmesa``.
Where none can be made (no libEGL, no libOSMesa: see the README), or with
``backend="matplotlib"``, the frames are a 3-D stick figure of the same
kinematics drawn by matplotlib.  ``Frames.backend`` says which one drew them.
"""

import importlib
import io
import os
from typing import NamedTuple

import matplotlib.pyplot as plt
import mujoco
import numpy as np

from pitchjax import flight, results, sim
from pitchjax.model import Model

BACKENDS = ("egl", "osmesa", "matplotlib")
CAMERAS = ("side", "behind")  # the MJCF's cameras
_TRACE_RGBA = np.array([1.0, 0.55, 0.1, 1.0], np.float32)
_TRACE_RADIUS = 0.006  # m
_FIELD_RGBA = np.array([1.0, 1.0, 1.0, 1.0], np.float32)
_ZONE_RGBA = np.array([0.2, 0.5, 1.0, 1.0], np.float32)
_FIELD_RADIUS = 0.002  # per m of the camera's distance: the flight, the plate's and the zone's edges, 2 pixels wide
_CHAIN = ("trunk", "upper_arm", "forearm", "hand", "ball")  # bodies of the stick figure, proximal first


class Frames(NamedTuple):
  """Attributes:
  images: (F, H, W, 3) uint8 RGB.
  time: (F,) simulated time of each frame (s).
  backend: the backend that drew them (``BACKENDS``).
  """

  images: np.ndarray
  time: np.ndarray
  backend: str


def render(
  model: Model,
  traj: sim.Trajectory,
  *,
  frames: int = 31,
  camera: str = "side",
  backend: str | None = None,
  width: int = 640,
  height: int = 480,
  pitch: flight.Pitch | None = None,
  flight_frames: int = 12,
) -> Frames:
  """Renders an unbatched trajectory at ``frames`` evenly spaced samples, first and last included.

  Given the trajectory's ``pitch``, ``flight_frames`` more follow the ball's
  flight to the plate (evenly spaced in its time, the last at the plate),
  from a camera beside the field, the arm held at release.

  Args:
    model: the arm.
    traj: one trajectory (``pitchjax.simulate`` of one timing vector).
    frames: number of frames, >= 2.
    camera: one of the MJCF's cameras (``CAMERAS``).
    backend: one of ``BACKENDS``; None tries the GL ones, then matplotlib.
    width, height: image size in pixels (at most the MJCF's offscreen buffer, 640 x 480, for GL).
    pitch: the ball's flight (``flight.pitch(model, traj)``, unbatched), or None for the arm alone.
    flight_frames: frames of the flight, >= 1 (with ``pitch``).

  Returns:
    The frames and the backend that drew them.

  Raises:
    ValueError: a batched trajectory, a bad frame count, camera, backend or size;
      or a GL backend named that cannot start.
  """
  q = np.asarray(traj.q, dtype=float)
  if q.ndim != 2:
    raise ValueError(f"render takes one trajectory, got joint angles of shape {q.shape}")
  if not (isinstance(frames, int) and frames >= 2):
    raise ValueError(f"frames must be an integer >= 2, got {frames!r}")
  if pitch is not None and not (isinstance(flight_frames, int) and flight_frames >= 1):
    raise ValueError(f"flight_frames must be an integer >= 1, got {flight_frames!r}")
  if camera not in CAMERAS:
    raise ValueError(f"camera must be one of {CAMERAS}, got {camera!r}")
  if backend is not None and backend not in BACKENDS:
    raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
  m = model.mj_model
  if not (0 < width <= m.vis.global_.offwidth and 0 < height <= m.vis.global_.offheight):
    raise ValueError(f"image size must be within {m.vis.global_.offwidth} x {m.vis.global_.offheight}")
  traj_time = np.asarray(traj.time, dtype=float)
  # Frames evenly spaced in time: the samples are not (the steps start at every switch).
  index = np.searchsorted(traj_time, np.linspace(traj_time[0], traj_time[-1], frames))
  index = np.unique(np.minimum(index, len(q) - 1))
  ball = np.asarray(traj.ball_pos, dtype=float)
  # Each frame: (joint angles, the ball's path so far, its time); the flight's frames hold the release pose.
  shots = [(q[i], ball[: i + 1], traj_time[i]) for i in index]
  scenery = ()
  if pitch is not None:
    path, flight_time = np.asarray(pitch.flight.pos, dtype=float), np.asarray(pitch.flight.time, dtype=float)
    if path.ndim != 2:
      raise ValueError(f"render draws one pitch's flight, got positions of shape {path.shape}")
    at = np.searchsorted(flight_time, np.linspace(0.0, flight_time[-1], flight_frames + 1)[1:])
    shots += [(q[-1], np.concatenate([ball, path[: i + 1]]), traj_time[-1] + flight_time[i]) for i in at]
    scenery = _field(pitch.field)
  time = np.array([t for _, _, t in shots])
  if backend == "matplotlib":
    return Frames(_stick_figure(model, shots, scenery, len(index), width, height), time, "matplotlib")
  names = (
    [backend] if backend is not None else list(dict.fromkeys([os.environ.get("MUJOCO_GL", "egl"), "egl", "osmesa"]))
  )
  errors = []
  for name in names:
    if name not in ("egl", "osmesa"):
      continue
    try:
      context = _GLContext(model, name, width, height)
    except Exception as e:  # any failure to start a GL backend means: try the next one
      errors.append(f"{name}: {type(e).__name__}: {e}")
      continue
    with context:
      arm = len(index)
      images = [
        context.draw(pose, trace, *((camera, ()) if k < arm else (None, scenery)))
        for k, (pose, trace, _) in enumerate(shots)
      ]
      return Frames(np.stack(images), time, name)
  if backend is not None:
    raise ValueError(f"the {backend} backend cannot start ({'; '.join(errors)})")
  return Frames(_stick_figure(model, shots, scenery, len(index), width, height), time, "matplotlib")


def _field(field: flight.Field) -> list:
  """The plate's outline on its ground and the zone's rectangle above its front edge: ``(a, b, rgba)`` segments."""
  x0, x1, half, ground = field.plate_x, field.plate_x + field.plate_width, field.plate_width / 2, -field.mound
  bottom, top = (ground + h for h in field.zone)

  def loop(corners, rgba):
    return [(np.array(a), np.array(b), rgba) for a, b in zip(corners, corners[1:] + corners[:1], strict=True)]

  plate = [(x0, ground, -half), (x0, ground, half), (x1, ground, half), (x1, ground, -half)]
  zone = [(x0, bottom, -half), (x0, bottom, half), (x0, top, half), (x0, top, -half)]
  return loop(plate, _FIELD_RGBA) + loop(zone, _ZONE_RGBA)


def gif(frames: Frames, fps: float = 15.0, hold: float = 1.0) -> bytes:
  """The frames as the bytes of a looping GIF, the last one held ``hold`` seconds."""
  from PIL import Image  # matplotlib's own dependency

  images = [Image.fromarray(f) for f in frames.images]
  durations = [1000 / fps] * (len(images) - 1) + [1000 * hold]
  out = io.BytesIO()
  images[0].save(out, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0)
  return out.getvalue()


def png(image: np.ndarray) -> bytes:
  """One (H, W, 3) uint8 image as PNG bytes."""
  from PIL import Image

  out = io.BytesIO()
  Image.fromarray(image).save(out, format="PNG")
  return out.getvalue()


def output_format(path) -> str:
  """``"gif"`` or ``"png"``, from the file name; a ``ValueError`` for any other name."""
  path = os.fspath(path)
  if not path.endswith((".gif", ".png")):
    raise ValueError(f"the output must end in .gif or .png, got {path!r}")
  return path[-3:]


def save(frames: Frames, path, fps: float = 15.0):
  """Writes ``.gif`` (the animation) or ``.png`` (the last frame, with the whole path traced), atomically."""
  data = gif(frames, fps) if output_format(path) == "gif" else png(frames.images[-1])
  results.write_atomic(path, data)


class _GLContext:
  """A headless MuJoCo GL context with its scene, for one size; a context manager that frees it."""

  def __init__(self, model, name, width, height):
    self.m, self.d = model.mj_model, mujoco.MjData(model.mj_model)
    self.gl = importlib.import_module(f"mujoco.{name}").GLContext(width, height)
    self.gl.make_current()
    self.scene = mujoco.MjvScene(self.m, maxgeom=2000)
    self.option, self.cam = mujoco.MjvOption(), mujoco.MjvCamera()
    self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
    self.context = mujoco.MjrContext(self.m, mujoco.mjtFontScale.mjFONTSCALE_100)
    mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
    self.viewport = mujoco.MjrRect(0, 0, width, height)

  def __enter__(self):
    return self

  def __exit__(self, *exc):
    self.context.free()
    self.gl.free()

  def draw(self, q, trace, camera, scenery=()):
    """One image: the arm at ``q``, the ball's path ``trace`` and the ``scenery`` segments, from the MJCF's
    ``camera``, or (None) from beside the field, its whole length in view."""
    self.d.qpos[:] = q
    mujoco.mj_forward(self.m, self.d)
    radius = _TRACE_RADIUS  # m
    if camera is None:
      self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
      ends = np.array([p for a, b, _ in scenery for p in (a, b)] + list(trace))
      self.cam.lookat[:] = (ends.min(axis=0) + ends.max(axis=0)) / 2
      # MuJoCo's free camera takes z as up; this world's up is y.  Looking straight along -z (elevation -90,
      # less a hair) from the pitcher's right, with azimuth 90, puts y up in the image and the batter right.
      self.cam.distance, self.cam.azimuth, self.cam.elevation = 1.05 * np.ptp(ends[:, 0]), 90.0, -89.9
      radius = _FIELD_RADIUS * self.cam.distance
    else:
      self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
      self.cam.fixedcamid = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    mujoco.mjv_updateScene(self.m, self.d, self.option, None, self.cam, mujoco.mjtCatBit.mjCAT_ALL, self.scene)
    trail = [(a, b, _TRACE_RGBA) for a, b in zip(trace[:-1], trace[1:], strict=True)]
    for a, b, rgba in trail + list(scenery):
      if self.scene.ngeom == self.scene.maxgeom:
        break
      geom = self.scene.geoms[self.scene.ngeom]
      mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
      mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, a, b)
      self.scene.ngeom += 1
    mujoco.mjr_render(self.viewport, self.scene, self.context)
    rgb = np.empty((self.viewport.height, self.viewport.width, 3), np.uint8)
    mujoco.mjr_readPixels(rgb, None, self.viewport, self.context)
    return np.flipud(rgb)


def _stick_figure(model, shots, scenery, arm, width, height):
  """Matplotlib frames: the chain hip-neck-shoulder-elbow-wrist-ball in 3-D, with the ball's path traced; after
  the first ``arm`` frames, the scenery's segments (the plate and the zone), the whole field in view."""
  m, d = model.mj_model, mujoco.MjData(model.mj_model)
  bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in _CHAIN]

  def figure(pose):
    d.qpos[:] = pose
    mujoco.mj_kinematics(m, d)
    hip = d.xpos[bodies[0]]
    neck = hip + [0, m.body_pos[bodies[1], 1], 0]  # the shoulder line's height on the trunk (its axis is y)
    return np.concatenate([[hip, neck], d.xpos[bodies[1:]]])

  points = [figure(pose) for pose, _, _ in shots]

  def view(k):
    """The centre and half-width of the cube in view: the arm's frames', or everything's."""
    every = [*points[:k], *(trace for _, trace, _ in shots[:k]), *([a, b] for a, b, _ in scenery if k > arm)]
    lo, hi = np.concatenate(every).min(axis=0), np.concatenate(every).max(axis=0)
    return (lo + hi) / 2, (hi - lo).max() / 2 + 0.05

  views = (view(arm), view(len(shots)))
  images = []
  fig = plt.figure(figsize=(width / 100, height / 100), dpi=100)
  for k, (p, (_, b, t)) in enumerate(zip(points, shots, strict=True)):
    centre, half = views[k >= arm]
    fig.clf()
    ax = fig.add_subplot(projection="3d")
    # World y is up: drawn as matplotlib's z.
    ax.plot(p[:, 0], p[:, 2], p[:, 1], "-o", color="tab:blue", lw=3, ms=4)
    ax.plot(b[:, 0], b[:, 2], b[:, 1], color="tab:orange", lw=2)
    ax.plot(*[[v] for v in (b[-1, 0], b[-1, 2], b[-1, 1])], "o", color="k", ms=6)
    for a0, a1, rgba in scenery if k >= arm else ():
      ax.plot(*[[a0[k], a1[k]] for k in (0, 2, 1)], color=tuple(rgba[:3] * 0.8), lw=1.5)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[2] - half, centre[2] + half)
    ax.set_zlim(centre[1] - half, centre[1] + half)
    ax.set_xlabel("x toward the batter (m)")
    ax.set_ylabel("z (m)")
    ax.set_zlabel("y up (m)")
    ax.set_title(f"t = {1e3 * t:.1f} ms (matplotlib stick figure: no GL)")
    fig.canvas.draw()
    images.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
  plt.close(fig)
  return np.stack(images)
