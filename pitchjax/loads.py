"""Joint loads: what the shoulder and the elbow carry, in the components a biomechanist reads.

A hinge transmits a full 6-D load: the torque about its axis (the MTG and
passive torques) and the force and moments that the joint's structure (bone,
ligament, capsule) carries.  The load at a joint is the force and moment that
the proximal segment exerts on the distal one, with everything below it, at
the joint centre: MuJoCo's interaction force (``cfrc_int`` after
``mj_rnePostConstraint``), by inverse dynamics of the distal subtree.
``pitchjax.chain.loads`` computes it in the chain's fused arithmetic;
``from_mjx`` and ``from_mujoco`` read it from MJX and MuJoCo C.

Each joint's load is expressed in the frame its hinges turn the distal body
to, the last one excepted where it has several: that one is the humerus's
axial spin (``docs/loads.md`` derives every sign):

* shoulder, the frame of horizontal flexion (and, in the upper body, of
  abduction): it follows the humerus, not its axial spin: x anterior, y
  superior (the trunk's axis, at the paper's 90 deg of abduction), z along the
  humerus, distal;
* elbow, the forearm's frame: x anterior (in the anatomical position), y the
  flexion axis (lateral), z along the forearm, distal.

A component is one coordinate of that frame, signed so that positive is the
direction the literature reports (Fleisig et al. 1995): a proximal force
resists distraction, a varus moment resists the valgus load of the cocked arm.
"""

from typing import NamedTuple

import jax.numpy as jnp
import mujoco
import numpy as np

from pitchjax import model as model_lib

# The bodies whose load from their parent is reported, and the joint each stands for.
BODIES = ("upper_arm", "forearm")
JOINTS = ("shoulder", "elbow")


class Component(NamedTuple):
  """One load component: its joint, its frame coordinate (0-2 force, 3-5 moment), the sign that names it."""

  joint: str
  coordinate: int
  sign: float

  @property
  def unit(self) -> str:
    return "N" if self.coordinate < 3 else "N m"


_FX, _FY, _FZ, _MX, _MY, _MZ = range(6)
COMPONENTS = {
  "shoulder_proximal_force": Component("shoulder", _FZ, -1.0),
  "shoulder_anterior_force": Component("shoulder", _FX, 1.0),
  "shoulder_superior_force": Component("shoulder", _FY, 1.0),
  "shoulder_internal_rotation": Component("shoulder", _MZ, -1.0),
  "shoulder_horizontal_adduction": Component("shoulder", _MY, 1.0),
  "shoulder_abduction": Component("shoulder", _MX, -1.0),
  "elbow_proximal_force": Component("elbow", _FZ, -1.0),
  "elbow_anterior_force": Component("elbow", _FX, 1.0),
  "elbow_medial_force": Component("elbow", _FY, -1.0),
  "elbow_varus": Component("elbow", _MX, 1.0),
  "elbow_flexion": Component("elbow", _MY, 1.0),
  "elbow_pronation": Component("elbow", _MZ, -1.0),
}
NAMES = tuple(COMPONENTS)
SIZE = len(NAMES)


def anatomical(frame_loads, wanted=NAMES) -> tuple:
  """The ``SIZE`` components (``NAMES`` order) from each joint's 6 frame coordinates (``JOINTS`` order).

  Those not in ``wanted`` are the constant 0.0: in a traced function the
  arithmetic that only they need is then dead, and XLA drops it.  Works on
  scalars (the chain's tuples) and on arrays alike.
  """
  return tuple(
    c.sign * frame_loads[JOINTS.index(c.joint)][c.coordinate] if name in wanted else 0.0
    for name, c in COMPONENTS.items()
  )


def _in_load_frame(m, xp, body, qpos, cfrc_int, subtree_com, xanchor, xmat):
  """Body ``body``'s ``cfrc_int`` moved to its first hinge's anchor and turned to its load frame: 6 coordinates.

  ``cfrc_int`` is referred to the subtree centre of mass of the body's root, in
  world axes; the frame is the body's, with the rotation of its last hinge
  undone if it has several (``pitchjax.chain.loads``).
  """
  j = m.body_jntadr[body]
  force = cfrc_int[body, 3:]
  moment = cfrc_int[body, :3] + xp.cross(subtree_com[m.body_rootid[body]] - xanchor[j], force)
  frame = xmat[body].reshape(3, 3)
  if m.body_jntnum[body] > 1:
    k = j + m.body_jntnum[body] - 1
    angle = qpos[m.jnt_qposadr[k]] - m.qpos0[m.jnt_qposadr[k]]
    frame = frame @ _rotation(xp, np.asarray(m.jnt_axis[k], dtype=float), -angle)
  return xp.concatenate([frame.T @ force, frame.T @ moment])


def _rotation(xp, axis, angle):
  """Rotation by ``angle`` about the unit ``axis`` (Rodrigues' formula)."""
  k = np.cross(np.eye(3), axis)
  return xp.eye(3) + xp.sin(angle) * k + (1 - xp.cos(angle)) * (k @ k)


def body_ids(m: mujoco.MjModel) -> tuple:
  """The ids of ``BODIES`` in ``m``."""
  return tuple(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) for name in BODIES)


def from_mujoco(m, d) -> np.ndarray:
  """The components (SIZE,) from MuJoCo C data on which ``mj_forward`` and ``mj_rnePostConstraint`` have run."""
  frame = [_in_load_frame(m, np, b, d.qpos, d.cfrc_int, d.subtree_com, d.xanchor, d.xmat) for b in body_ids(m)]
  return np.array(anatomical(frame))


def from_mjx(mj_model, mjx_model, d):
  """The components (SIZE,) from MJX data with ``qacc`` set and kinematics, com_pos and com_vel run: traceable."""
  d = model_lib.mjx().rne_postconstraint(mjx_model, d)
  cfrc_int = d._impl.cfrc_int  # MJX 3.17 keeps it with the implementation's fields (Data.cfrc_int is deprecated)
  frame = [
    _in_load_frame(mj_model, jnp, b, d.qpos, cfrc_int, d.subtree_com, d.xanchor, d.xmat) for b in body_ids(mj_model)
  ]
  return jnp.stack(anatomical(frame))


def limit_vector(limits: dict | None) -> np.ndarray:
  """Upper bounds (SIZE,) on each component's magnitude (N, N m; inf where none) from ``{name: limit}``.

  Raises:
    ValueError: an unknown component, or a limit that is not a positive number.
  """
  out = np.full(SIZE, np.inf)
  for name, value in (limits or {}).items():
    if name not in COMPONENTS:
      raise ValueError(f"no load component {name!r}; the components are {', '.join(NAMES)}")
    if isinstance(value, bool) or not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
      raise ValueError(f"the limit on {name} must be a positive number ({COMPONENTS[name].unit}), got {value!r}")
    out[NAMES.index(name)] = value
  return out
