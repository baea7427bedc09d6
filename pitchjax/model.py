"""The pitching arm: the MJCF loaded once, name maps, the MTG set, the initial state and the athlete.

``load_model`` reads ``assets/pitcher.xml`` on the host (for an athlete, edited
with ``mujoco.MjSpec`` first: ``pitchjax.athlete``), checks that it has the
joints and the ball this package relies on, puts it on the device with
``mjx.put_model(m, impl="jax")`` and reads its tree for ``pitchjax.chain``.
The paper's numbers come from ``pitchjax.paper``; this module turns them into
the arrays the simulator uses.  ``scaled`` changes a loaded model's parameters
(``PARAMETERS``) by factors that may be traced: what the parameter sensitivity
differentiates.
"""

import contextlib
import dataclasses
import functools
import importlib.resources
import io
import pathlib
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from pitchjax import athlete as athlete_lib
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

# Table III's coefficients of the passive law, per joint (mtg.passive_torque).
PASSIVE_COEFFICIENTS = ("k1", "k2", "k3", "k4", "theta1", "theta2")

# What ``scaled`` can change, each by a factor on the loaded model's value: the
# trunk's height above the ground (its hips', which moves the release point),
# each segment's length (every position in its frame), mass and inertia (its
# tensor), each MTG's T_max and omega_max, each joint's passive coefficients,
# the passive damping c1, each joint's initial velocity (Table II).  The segments are the MJCF's bodies of those names.
PARAMETERS = (
  "hip_height",
  *(f"{s}.{f}" for s in athlete_lib.SEGMENTS for f in athlete_lib.SEGMENT_FIELDS),
  *(f"{m}.{f}" for m in MTGS for f in ("t_max", "omega_max")),
  *(f"{j}.{c}" for j in JOINTS for c in PASSIVE_COEFFICIENTS),
  "c1",
  *(f"{j}.qdot0" for j in JOINTS),
)
# Factors that act on several parameters at once (an athlete's strength rule).
GROUPS = {
  "t_max": tuple(f"{m}.t_max" for m in MTGS),
  "omega_max": tuple(f"{m}.omega_max" for m in MTGS),
  "passive_torque": (*(f"{j}.{c}" for j in JOINTS for c in ("k1", "k3")), "c1"),
}

# Where a segment's length is read in the MJCF (Table I's lengths): the offset of
# the body it carries along its long axis (the trunk's is y, the arm's z), and
# for the hand, the far end of its geom.
_LENGTH = {
  "trunk": ("body", "upper_arm", 1),
  "upper_arm": ("body", "forearm", 2),
  "forearm": ("body", "hand", 2),
  "hand": ("geom", "hand", 2),
}
# The axis of Table I's moment of inertia: the trunk's long axis, the arm's transverse.
_INERTIA_AXIS = {"trunk": 1, "upper_arm": 0, "forearm": 0, "hand": 0}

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


def joint_t_max(params: mtg.Params) -> jax.Array:
  """(5,) each joint's torque limit (N m): the largest T_max of its MTGs, the paper's per-joint values (section II.B)
  for its MTG set, an athlete's for his."""
  return jnp.max(params.mtg_to_joint * params.t_max[None, :], axis=1)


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
    athlete: whose arm this is (``pitchjax.athlete``).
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
  athlete: athlete_lib.Athlete = athlete_lib.Athlete()


def load_model(
  path=None,
  *,
  dynamics: str = "chain",
  athlete: athlete_lib.Athlete | str | pathlib.Path | None = None,
  height: float | None = None,
  mass: float | None = None,
) -> Model:
  """Loads the MJCF once on the host and puts it on the device.

  A second call with the same file (unchanged), athlete and
  ``jax_enable_x64`` setting returns the same model.

  Args:
    path: an MJCF file; by default the packaged ``assets/pitcher.xml``, the
      paper's average male (the reference an athlete is scaled from).
    dynamics: ``"chain"`` (the default: ``pitchjax.chain``, the tree's dynamics
      as one fused expression) or ``"mjx"`` (MJX's stages); the two agree to
      round-off (``tests/test_chain.py``).
    athlete: a ``pitchjax.athlete.Athlete``, a dict of one (``athlete.from_dict``)
      or a TOML or JSON file of one: the MJCF is scaled to it with
      ``mujoco.MjSpec`` and its MTGs with it (the paper's athlete: the MJCF as it is).
    height, mass: body height (m) and mass (kg) of an athlete otherwise the
      reference's (instead of ``athlete``).

  Returns:
    The model.

  Raises:
    ValueError: an unknown ``dynamics``; a bad athlete, or one given twice; or
      the file is missing, not valid MJCF, lacks the joints (in order, all
      hinges) or the ``ball`` site this package relies on, or has what
      ``pitchjax.sim``'s dynamics leave out (actuators, tendons, constraints,
      contacts, passive forces).
  """
  if dynamics not in DYNAMICS:
    raise ValueError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
  if isinstance(athlete, (str, pathlib.Path)):
    athlete = athlete_lib.from_file(athlete)
  elif isinstance(athlete, dict):
    athlete = athlete_lib.from_dict(athlete)
  elif athlete is not None and not isinstance(athlete, athlete_lib.Athlete):
    raise ValueError(f"athlete must be an Athlete, a dict or a file, got {type(athlete).__name__}")
  if height is not None or mass is not None:
    if athlete is not None:
      raise ValueError("give an athlete or a height and mass, not both")
    reference = athlete_lib.Athlete()
    athlete = athlete_lib.Athlete(
      height=reference.height if height is None else height, mass=reference.mass if mass is None else mass
    )
  if athlete is not None and athlete.is_reference:
    athlete = None  # the MJCF as it is: the same model, and its compiled programs, as load_model()'s
  path = pathlib.Path(path).resolve() if path is not None else default_path()
  if not path.is_file():
    raise ValueError(f"no MJCF file at {path}")
  # Cached on what decides the result, so that a second call reuses the model
  # and with it every rollout already compiled for it.
  return _load(path, path.stat().st_mtime_ns, jax.config.jax_enable_x64, dynamics, athlete)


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
def _load(path: pathlib.Path, mtime_ns: int, x64: bool, dynamics: str, athlete) -> Model:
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
  params, qdot0 = mtg_params(), QDOT0
  if athlete is not None:
    missing = [s for s in athlete_lib.SEGMENTS if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, s) < 0]
    if missing or mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hand") < 0:
      raise ValueError(
        f"{path}: an athlete scales the bodies {athlete_lib.SEGMENTS} and the geom 'hand'; "
        f"missing: {', '.join(missing) or 'the geom hand'}"
      )
    factors = athlete.factors(segment_values(m))
    m = _build(path, _body_factors(m, factors))
    params, qdot0 = _scaled_mtgs(params, qdot0, factors)
  else:
    athlete = athlete_lib.Athlete()
  mx = mjx.put_model(m, impl="jax")
  return Model(m, mx, params, Q0, qdot0, ball, path, dynamics, chain.tree(m, ball), athlete)


def segment_values(m: mujoco.MjModel) -> dict:
  """Per ``(segment, field)`` of ``pitchjax.athlete``, the model's value: Table I's length (m), mass (kg) and moment
  of inertia (kg m^2) for the MJCF ``m``."""
  out = {}
  for s in athlete_lib.SEGMENTS:
    kind, name, axis = _LENGTH[s]
    if kind == "body":
      length = m.body(name).pos[axis]
    else:
      length = m.geom(name).pos[axis] + m.geom(name).size[axis]
    body = m.body(s)
    out |= {
      (s, "length"): float(length),
      (s, "mass"): float(body.mass[0]),
      (s, "inertia"): float(body.inertia[_INERTIA_AXIS[s]]),
    }
  return out


_UNITS = {
  "length": "m",
  "mass": "kg",
  "inertia": "kg m^2",
  "t_max": "N m",
  "omega_max": "rad/s",
  "k1": "N m",
  "k2": "1/rad",
  "k3": "N m",
  "k4": "1/rad",
  "theta1": "rad",
  "theta2": "rad",
  "qdot0": "rad/s",
}


def parameter_value(model: Model, name: str) -> float:
  """The loaded model's value of parameter ``name`` (``PARAMETERS``; SI, ``parameter_unit``)."""
  field = name.rsplit(".", 1)[-1]
  owner = name.rsplit(".", 1)[0]
  if name == "hip_height":
    return float(model.mj_model.body("trunk").pos[1])
  if name == "c1":
    return float(model.params.c1)
  if field in athlete_lib.SEGMENT_FIELDS:
    return segment_values(model.mj_model)[owner, field]
  if field in ("t_max", "omega_max"):
    return float(getattr(model.params, field)[MTGS.index(owner)])
  if field == "qdot0":
    return float(model.qdot0[JOINTS.index(owner)])
  return float(model.params.passive[JOINTS.index(owner), PASSIVE_COEFFICIENTS.index(field)])


def parameter_unit(name: str) -> str:
  """The unit of parameter ``name``'s value."""
  return {"hip_height": "m", "c1": "N m s/rad"}.get(name) or _UNITS[name.rsplit(".", 1)[-1]]


def _factor(factors: dict, name: str):
  """The factor on parameter ``name``: its own times its groups' (1.0 where none is given)."""
  out = factors.get(name, 1.0)
  for group, members in GROUPS.items():
    if name in members and group in factors:
      out = out * factors[group]
  return out


def check_factors(factors: dict) -> None:
  """Raises ValueError naming a key of ``factors`` that is neither a parameter nor a group."""
  for name in factors:
    if name not in PARAMETERS and name not in GROUPS:
      raise ValueError(f"unknown parameter {name!r}; the parameters are {PARAMETERS} and the groups {tuple(GROUPS)}")


class _BodyFactors(NamedTuple):
  """How one body's values scale: its offset in its parent (per component), the positions in its own frame, its
  mass and its inertia."""

  pos: tuple
  frame: object
  mass: object
  inertia: object


def _body_factors(m: mujoco.MjModel, factors: dict) -> tuple:
  """Per body of ``m``, the ``_BodyFactors`` that ``factors`` (``PARAMETERS`` and ``GROUPS`` named) imply."""
  check_factors(factors)
  names = [m.body(b).name for b in range(m.nbody)]
  out = []
  for b, name in enumerate(names):
    parent = names[m.body_parentid[b]] if b else None
    if parent == "world":
      pos = (_factor(factors, "hip_height"),) * 3
    elif parent in athlete_lib.SEGMENTS:
      lam = _factor(factors, f"{parent}.length")
      # A body that is no segment (the ball) moves along its parent's long axis only.
      axis = _LENGTH[parent][2]
      pos = tuple(lam if name in athlete_lib.SEGMENTS or i == axis else 1.0 for i in range(3))
    else:
      pos = (1.0,) * 3
    if name in athlete_lib.SEGMENTS:
      frame, mass, inertia = (_factor(factors, f"{name}.{f}") for f in athlete_lib.SEGMENT_FIELDS)
    else:
      frame = mass = inertia = 1.0
    out.append(_BodyFactors(pos, frame, mass, inertia))
  return tuple(out)


def _build(path: pathlib.Path, body_factors: tuple) -> mujoco.MjModel:
  """The MJCF at ``path`` with each body scaled by its ``_BodyFactors``, edited with ``mujoco.MjSpec``."""
  spec = mujoco.MjSpec.from_file(str(path))
  for body, f in zip(spec.bodies, body_factors, strict=True):
    body.pos = body.pos * np.asarray(f.pos)
    body.ipos = body.ipos * f.frame
    body.mass = body.mass * f.mass
    body.inertia = body.inertia * f.inertia
    for element in (*body.geoms, *body.joints, *body.sites):
      element.pos = element.pos * f.frame
    for geom in body.geoms:
      geom.fromto = geom.fromto * f.frame
      geom.size = geom.size * f.frame
  return spec.compile()


def _scaled_mtgs(params: mtg.Params, qdot0, factors: dict):
  """The MTG set and the initial velocities with ``factors`` applied."""

  def stack(names):  # host floats stay NumPy (float64); traced factors make an array of the trace's
    values = [_factor(factors, n) for n in names]
    return np.array(values) if all(isinstance(v, float) for v in values) else jnp.stack(values)

  params = params._replace(
    t_max=params.t_max * stack([f"{k}.t_max" for k in MTGS]),
    omega_max=params.omega_max * stack([f"{k}.omega_max" for k in MTGS]),
    passive=params.passive
    * stack([f"{j}.{c}" for j in JOINTS for c in PASSIVE_COEFFICIENTS]).reshape(params.passive.shape),
    c1=params.c1 * _factor(factors, "c1"),
  )
  return params, qdot0 * stack([f"{j}.qdot0" for j in JOINTS])


def scaled(model: Model, factors: dict) -> Model:
  """``model`` with its parameters multiplied by ``factors``, which may be traced (the chain dynamics only).

  The same scaling as an athlete's MJCF (``load_model(athlete=...)``), applied
  to the loaded arrays instead of the file: the chain's constants that are
  zero stay zero (``pitchjax.chain.scaled``), so the rollout keeps its form.

  Args:
    model: the arm, with ``dynamics="chain"``.
    factors: per ``PARAMETERS`` or ``GROUPS`` name, a scalar factor (a float or
      a traced scalar); the others are 1.

  Returns:
    A model to pass to ``pitchjax.sim.rollout`` within the same trace (it is
    not cached: every compiled program of its own).  Its ``mj_model``,
    ``mjx_model`` and ``athlete`` stay the loaded model's: for an athlete's
    own MJCF (render, MuJoCo C), ``load_model(athlete=...)``.

  Raises:
    ValueError: an unknown name, or MJX's dynamics.
  """
  if model.dynamics != "chain":
    raise ValueError("scaled needs the chain dynamics (load_model(dynamics='chain'))")
  tree = chain.scaled(model.tree, _body_factors(model.mj_model, factors))
  params, qdot0 = _scaled_mtgs(model.params, model.qdot0, factors)
  return dataclasses.replace(model, tree=tree, params=params, qdot0=qdot0)
