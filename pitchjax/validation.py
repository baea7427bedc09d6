"""The upper-body model against measured pitchers (issue 33): what its pitch is, in the quantities the literature
reports (``literature.PITCHERS``), and how far from the published means.

The quantities are read from a trajectory with MuJoCo C (``mujoco.mj_kinematics``
, ``mj_comPos``, ``mj_comVel`` and ``mj_objectVelocity`` at every step boundary): the segments' angular
velocities about the vertical (world y) toward the plate (a segment's recoil away from it is not the
published peak's), the joints' peak velocities, the
trunk's tilt against the vertical at release (``model.TRUNK_TILTS``: forward, toward the
plate, in the x-y plane; lateral, toward the glove side, in the y-z plane), the anatomical
shoulder abduction at release (90 deg plus the model's angle), the times of the
peaks as fractions of the simulated time (foot contact to release), and the
loads' peaks (``pitchjax.loads``).
"""

import mujoco
import numpy as np

from pitchjax import literature, sim
from pitchjax import loads as loads_lib
from pitchjax import model as model_lib
from pitchjax.model import Model


def quantities(model: Model, traj: sim.Trajectory) -> dict:
  """The ``literature.PITCHERS`` quantities of one unbatched trajectory of the upper-body model (with its loads).

  Raises:
    ValueError: a model without the upper body's joints, or a trajectory without loads.
  """
  needed = ("pelvis_rotation", "shoulder_rotation", "shoulder_abduction", "elbow")
  if not set(needed) <= set(model.joints) or model.definition.trunk is None:
    raise ValueError(
      f"the validation reads the upper body's pelvis, thorax and shoulder: not the {model.definition.name} model"
    )
  if traj.load_peak is None:
    raise ValueError("the validation reads the loads: simulate with loads=True")
  m, d = model.mj_model, mujoco.MjData(model.mj_model)
  q, qdot, time = (np.asarray(a, dtype=float) for a in (traj.q, traj.qdot, traj.time))
  thorax, vel = m.body(model.definition.trunk).id, np.zeros(6)
  spin = []
  for qi, vi in zip(q, qdot, strict=True):
    d.qpos[:], d.qvel[:] = qi, vi
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_comVel(m, d)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, thorax, vel, 0)
    spin.append(vel[1])  # about world y
  axis = d.xmat[thorax].reshape(3, 3)[:, 1]  # the thorax's long axis at release (the last state)
  j = {name: model.joints.index(name) for name in needed}
  pelvis, thorax_w = np.rad2deg(qdot[:, j["pelvis_rotation"]]), np.rad2deg(np.asarray(spin))
  extension, internal = np.rad2deg(-qdot[:, j["elbow"]]), np.rad2deg(-qdot[:, j["shoulder_rotation"]])
  er = np.rad2deg(q[:, j["shoulder_rotation"]])
  forward_tilt, lateral_tilt = model_lib.trunk_tilts_deg(axis)
  peak = np.asarray(traj.load_peak, dtype=float).max(axis=0)
  duration = time[-1]
  return {
    "ball_speed": float(np.linalg.norm(np.asarray(traj.ball_vel[-1], dtype=float))),
    "ball_velocity_x": float(traj.ball_vel[-1][0]),
    "peak_pelvis_angular_velocity": float(pelvis.max()),
    "peak_thorax_angular_velocity": float(thorax_w.max()),
    "peak_elbow_extension_velocity": float(extension.max()),
    "peak_shoulder_internal_rotation_velocity": float(internal.max()),
    "max_external_rotation": float(er.max()),
    "shoulder_abduction_at_release": float(90.0 + np.rad2deg(q[-1, j["shoulder_abduction"]])),
    "trunk_forward_tilt_at_release": float(forward_tilt),
    "trunk_lateral_tilt_at_release": float(lateral_tilt),
    "time_of_peak_pelvis": float(time[pelvis.argmax()] / duration),
    "time_of_peak_thorax": float(time[thorax_w.argmax()] / duration),
    "time_of_max_external_rotation": float(time[er.argmax()] / duration),
    "time_of_peak_elbow_extension_velocity": float(time[extension.argmax()] / duration),
    "elbow_varus": float(peak[loads_lib.NAMES.index("elbow_varus")]),
    "shoulder_proximal_force": float(peak[loads_lib.NAMES.index("shoulder_proximal_force")]),
    "release_height": float(traj.ball_pos[-1][1]),
    "release_x": float(traj.ball_pos[-1][0]),
  }


def table(values: dict, label: str = "model") -> list[str]:
  """Markdown rows: each ``literature.PITCHERS`` target beside ``values`` (``quantities``), in SDs where one is given,
  "> 2 SD" marked."""
  lines = [f"| quantity | {label} | published mean ± SD | z | source |", "| --- | --- | --- | --- | --- |"]
  for t in literature.PITCHERS:
    v = values[t.quantity]
    z = "" if t.sd is None else f"{(v - t.mean) / t.sd:+.1f}" + (" **> 2 SD**" if abs(v - t.mean) > 2 * t.sd else "")
    spread = f"{t.mean:g}" + ("" if t.sd is None else f" ± {t.sd:g}")
    lines.append(f"| {t.quantity.replace('_', ' ')} ({t.unit}) | {v:.3g} | {spread} | {z} | {t.source} |")
  return lines
