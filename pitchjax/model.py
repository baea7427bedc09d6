"""The pitching arm: the MJCF loaded once, name maps, the MTG set and the initial state.

``load_model`` reads ``assets/pitcher.xml`` on the host, checks that it has the
joints and the ball this package relies on, puts it on the device with
``mjx.put_model(m, impl="jax")`` and reads its tree for ``pitchjax.chain``.
The paper's numbers come from ``pitchjax.paper``; this module turns them into
the arrays the simulator uses.
"""

import contextlib
import dataclasses
import functools
import importlib.resources
import io
import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from pitchjax import chain, mtg, paper

# mujoco-mjx prints "Failed to import warp" to stdout when its optional Warp
# backend is absent; this package uses the JAX implementation only.
with contextlib.redirect_stdout(io.StringIO()):
  from mujoco import mjx

# Generalized coordinates, in order (MJCF joint names).
JOINTS = ("trunk_rotation", "shoulder_horizontal", "shoulder_rotation", "elbow", "wrist")

# The seven MTGs, in Table IV's order, with the joint each drives and its sign
# there (the shortening rate of an MTG is its sign times its joint's velocity).
MTGS = ("MAR", "H_FLX", "IR", "E_FLX", "E_EXT", "W_EXT", "W_FLX")
MTG_JOINT = ("trunk_rotation", "shoulder_horizontal", "shoulder_rotation", "elbow", "elbow", "wrist", "wrist")
MTG_SIGN = (1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0)

# Per joint, the paper's maximum isometric torque (N m) and shortening rate (rad/s).
JOINT_T_MAX = (paper.T_MAX_TRUNK, paper.T_MAX_SHOULDER, paper.T_MAX_SHOULDER, paper.T_MAX_ELBOW, paper.T_MAX_WRIST)
JOINT_OMEGA_MAX = (paper.OMEGA_MAX_TRUNK,) + (paper.OMEGA_MAX_ARM,) * 4

# Initial state (Table II), rad and rad/s.
Q0 = np.deg2rad(paper.Q0_DEG)
QDOT0 = np.deg2rad(paper.QDOT0_DEG)

BALL_SITE = "ball"

# How a rollout computes the forward dynamics: "chain", the tree's dynamics written
# out for XLA to fuse (pitchjax.chain), or "mjx", MJX's stages (docs/speed.md).
DYNAMICS = ("chain", "mjx")

_ASSET = "pitcher.xml"


def default_path() -> pathlib.Path:
  """The packaged MJCF: in an installed wheel, an editable install, or a checkout on sys.path."""
  try:
    return pathlib.Path(str(importlib.resources.files("pitchjax.assets").joinpath(_ASSET)))
  except ModuleNotFoundError:  # not installed: the checkout's top-level assets/
    return pathlib.Path(__file__).resolve().parents[1] / "assets" / _ASSET


def mtg_params(dtype=None) -> mtg.Params:
  """The paper's MTG set (section II.B, Table III) as arrays of ``dtype``."""
  joint = np.array([JOINTS.index(j) for j in MTG_JOINT])
  mtg_to_joint = (np.arange(len(JOINTS))[:, None] == joint[None, :]).astype(float)
  values = mtg.Params(
    sign=MTG_SIGN,
    t_max=np.take(JOINT_T_MAX, joint),
    omega_max=np.take(JOINT_OMEGA_MAX, joint),
    mtg_to_joint=mtg_to_joint,
    passive=paper.PASSIVE,
    c1=paper.DAMPING_C1,
    r=paper.SHAPE_R,
    tr=paper.ECCENTRIC_TR,
    s=paper.SLOPE_S,
    t_act=paper.T_ACT,
    t_deact=paper.T_DEACT,
  )
  return mtg.Params(*(jnp.asarray(v, dtype=dtype) for v in values))


@dataclasses.dataclass(frozen=True, eq=False)
class Model:
  """A loaded pitching arm.  Hashed by identity: compiled rollouts are cached per model.

  Attributes:
    mj_model: the MuJoCo model, on the host.
    mjx_model: the same model on the default device (``impl="jax"``).
    params: the MTG set.
    q0: (5,) initial joint angles (rad), Table II.
    qdot0: (5,) initial joint velocities (rad/s), Table II.
    ball_site: id of the ``ball`` site.
    path: where the MJCF was read from.
    dynamics: how a rollout computes the forward dynamics, one of ``DYNAMICS``.
    tree: the MJCF's bodies and hinges for ``pitchjax.chain``.
  """

  mj_model: mujoco.MjModel
  mjx_model: mjx.Model
  params: mtg.Params
  q0: np.ndarray
  qdot0: np.ndarray
  ball_site: int
  path: pathlib.Path
  dynamics: str
  tree: chain.Tree


def load_model(path=None, *, dynamics: str = "chain") -> Model:
  """Loads the MJCF once on the host and puts it on the device.

  A second call with the same file (unchanged) and the same ``jax_enable_x64``
  setting returns the same model.

  Args:
    path: an MJCF file; by default the packaged ``assets/pitcher.xml``.
    dynamics: ``"chain"`` (the default: ``pitchjax.chain``, the tree's dynamics
      as one fused expression) or ``"mjx"`` (MJX's stages); the two agree to
      round-off (``tests/test_chain.py``).

  Returns:
    The model.

  Raises:
    ValueError: an unknown ``dynamics``; or the file is missing, not valid
      MJCF, lacks the joints (in order, all hinges) or the ``ball`` site this
      package relies on, or has what ``pitchjax.sim``'s dynamics leave out
      (actuators, tendons, constraints, contacts, passive forces).
  """
  if dynamics not in DYNAMICS:
    raise ValueError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
  path = pathlib.Path(path).resolve() if path is not None else default_path()
  if not path.is_file():
    raise ValueError(f"no MJCF file at {path}")
  # Cached on what decides the result, so that a second call reuses the model
  # and with it every rollout already compiled for it.
  return _load(path, path.stat().st_mtime_ns, jax.config.jax_enable_x64, dynamics)


def _unsupported(m: mujoco.MjModel) -> list[str]:
  """What the MJCF has that ``pitchjax.sim``'s forward dynamics skips (every joint torque comes from pitchjax.mtg)."""
  collides = m.npair or np.any(m.geom_contype | m.geom_conaffinity)
  contacts = collides and not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
  checks = {
    "actuators": m.nu,
    "tendons": m.ntendon,
    "equality constraints": m.neq,
    "joint limits": np.any(m.jnt_limited),
    "contacts": contacts,
    "joint damping, stiffness or friction loss": np.any(m.dof_damping)
    or np.any(m.jnt_stiffness)
    or np.any(m.dof_frictionloss),
    "gravity compensation": np.any(m.body_gravcomp),
    "fluid forces": m.opt.density or m.opt.viscosity,
  }
  return [name for name, present in checks.items() if present]


@functools.lru_cache(maxsize=16)
def _load(path: pathlib.Path, mtime_ns: int, x64: bool, dynamics: str) -> Model:
  del mtime_ns, x64  # cache keys only
  try:
    m = mujoco.MjModel.from_xml_path(str(path))
  except ValueError as e:
    raise ValueError(f"{path} is not a valid MJCF model: {e}") from None
  names = tuple(m.joint(i).name for i in range(m.njnt))
  if names != JOINTS or m.nv != len(JOINTS) or np.any(m.jnt_type != mujoco.mjtJoint.mjJNT_HINGE):
    raise ValueError(f"{path}: expected hinge joints {JOINTS}, found {names}")
  ball = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, BALL_SITE)
  if ball < 0:
    raise ValueError(f"{path}: no site named {BALL_SITE!r}")
  if unsupported := _unsupported(m):
    raise ValueError(f"{path}: pitchjax's dynamics leave out {', '.join(unsupported)}; the MJCF must have none")
  mx = mjx.put_model(m, impl="jax")
  return Model(m, mx, mtg_params(), Q0, QDOT0, ball, path, dynamics, chain.tree(m, ball))
