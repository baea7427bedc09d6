"""The ball's flight from release to the front of home plate: gravity, drag and Magnus lift.

Frames: the model's world (``assets/pitcher.xml``): x toward the batter, y up,
z to the pitcher's right; the origin on the trunk's axis, on the mound's
ground.  The field is placed around it (``Field``): the rubber ``stride``
behind the trunk's axis at release, home plate's front edge 18.01 m in front
of the rubber, the plate's ground ``mound`` below the mound's, the plate
centred on z = 0.  Statcast's catcher's view maps to it as: its x (to the
catcher's right) is -z, its z (up, from the plate's ground) is y + mound, its
y (toward the pitcher) is -x (``report``).

The flight is integrated in x, not in time: the state (t, y, z, v) as a
function of x, from the release point to the plate's front edge in a fixed
number of RK4 steps (``N_STEPS``), so that the crossing is the last step,
without an event to locate, and everything is smooth in the release state
(gradients through it are those of a fixed computation).  That needs v_x > 0
all the way, which any ball thrown toward the batter has (drag slows it by a
fifth over the flight); a ball that leaves the hand at under 1 m/s toward the
batter does not reach the plate (``Flight.reaches``).

Every constant is in ``Air`` or ``Field``, with its source; the ball's mass
and radius are the model's (Table I).
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pitchjax import chain, sim
from pitchjax.model import Model

MPH = 0.44704  # m/s per mile an hour (exact)
FOOT = 0.3048  # m (exact)
INCH = 0.0254  # m (exact)
RPM = 2 * np.pi / 60  # rad/s per revolution a minute
N_STEPS = 16  # RK4 steps in x from release to the plate: benchmarks/results/flight_convergence.md
MIN_VX = 1.0  # m/s toward the batter at release, below which the ball is said not to reach the plate
SPINS = ("model", "none", "given")


class Air(NamedTuple):
  """The air and the ball's aerodynamics (``shared/REFERENCE.md``, "Ball flight").

  Attributes:
    rho: air density (kg/m^3), sea level.
    drag: drag coefficient C_D, a pitched ball's 0.30-0.40; the issue's 0.35.
    lift: (a, b, c) of Nathan's fit of the lift coefficient to the spin
      factor S = r |w| / |v|: C_L = a S / (b + c S).
    spin_decay: the spin's time constant (s), about 30 s.
  """

  rho: float = 1.2
  drag: float = 0.35
  lift: tuple = (1.12, 0.583, 2.333)
  spin_decay: float = 30.0


class Field(NamedTuple):
  """The field around the pitcher (Official Baseball Rules 2.01-2.02, unless said; metres).

  Attributes:
    stride: the rubber's distance behind the model's origin at release:
      the paper's arm-only model's trunk axis, a parameter of that model
      (MLB's average release extension, about 1.9 m, is a check on it:
      ``report``'s ``release_extension``); a model that places its rubber
      (``Model.stride``) replaces it (``field_of``).
    rubber_to_plate: the rubber to the plate's front edge: 60 ft 6 in to the
      plate's back point less its 17 in depth.
    mound: the mound's height above the plate's ground, 10 in.
    plate_width: 17 in, centred on z = 0.
    zone: the strike zone's bottom and top above the plate's ground, an
      average batter's (it depends on the batter).
  """

  stride: float = 1.5
  rubber_to_plate: float = 18.01
  mound: float = 0.254
  plate_width: float = 0.432
  zone: tuple = (0.46, 1.07)

  @property
  def plate_x(self) -> float:
    """The plate's front edge in the model's x (m)."""
    return self.rubber_to_plate - self.stride


AIR, FIELD = Air(), Field()


def field_of(model: Model) -> Field:
  """The field around ``model``'s pitcher: ``FIELD``, its rubber where the model places it (``Model.stride``)."""
  return FIELD if model.stride is None else FIELD._replace(stride=model.stride)


class Ball(NamedTuple):
  """The ball at release: centre position (3,), velocity (3,), angular velocity (3,), world frame (m, m/s, rad/s)."""

  pos: jax.Array
  vel: jax.Array
  spin: jax.Array


class Flight(NamedTuple):
  """The flight to the plate's front edge; leading batch dims first.

  Attributes:
    time: (..., N + 1) time since release (s), at each step.
    pos: (..., N + 1, 3) the ball's centre (m), world frame; its last row is the crossing.
    vel: (..., N + 1, 3) its velocity (m/s).
    reaches: (...,) whether it reaches the plate at all (v_x at release above ``MIN_VX``).
  """

  time: jax.Array
  pos: jax.Array
  vel: jax.Array
  reaches: jax.Array


class Pitch(NamedTuple):
  """A pitch from release to the plate; the arrays' leading dims are the rollouts'.

  Attributes:
    ball: the ball at release.
    flight: its flight to the plate's front edge.
    spinless: the same release's flight without spin (the break, Statcast's pfx, is the crossing against it).
    radius: the ball's radius (m).
    field: the field.
  """

  ball: Ball
  flight: Flight
  spinless: Flight
  radius: float
  field: Field

  @property
  def zone_miss(self) -> jax.Array:
    """How far (m) each ball passes outside the zone (0: a strike; ``zone_miss``)."""
    return zone_miss(self.flight.pos[..., -1, :], self.radius, self.field)


def pitch(
  model: Model,
  traj: sim.Trajectory,
  spin: str = "model",
  rpm: float = 2300.0,
  axis: float = 180.0,
  air: Air = AIR,
  field: Field | None = None,
  n_steps: int = N_STEPS,
) -> "Pitch":
  """The flight of each rollout's ball (over ``traj``'s leading dims) to the plate, and without spin beside it.

  Args:
    model: the arm (the ball's mass and radius, gravity).
    traj: rollouts; release is their end.
    spin: ``"model"``, the hand's angular velocity at release, which the
      welded ball shares (what the model predicts; a real ball leaves the
      fingertips spinning faster); ``"given"``, ``rpm`` about Statcast's
      ``spin_axis`` ``axis`` (deg; 180: backspin), transverse to the release
      velocity (a four-seam fastball: about 2200-2400 rpm); ``"none"``.
    air, field: the aerodynamics and the field (None: the model's, ``field_of``).
    n_steps: RK4 steps in x.

  Returns:
    The ``Pitch``.

  Raises:
    ValueError: an unknown spin, a negative spin rate, or a field that makes no sense.
  """
  field = field_of(model) if field is None else field
  check_aim(Aim(spin=spin, rpm=rpm, axis=axis, air=air, field=field))
  given = (float(rpm), float(axis)) if spin == "given" else (0.0, 0.0)  # a program for each spin read
  ball, spun, spinless = _pitch(model, spin, *given, _hashable(air), _hashable(field), n_steps)(traj)
  return Pitch(ball, spun, spinless, ball_constants(model)[1], field)


def _hashable(settings):
  """An ``Air`` or ``Field`` as floats and tuples of floats, whatever numbers or arrays it holds: a cache key."""
  return type(settings)(*(tuple(map(float, v)) if np.ndim(v) else float(v) for v in settings))


@functools.cache
def _pitch(model: Model, spin: str, rpm: float, axis: float, air: Air, field: Field, n_steps: int):
  """``pitch``'s ball and its two flights as one jitted function of a trajectory, for these settings: run eagerly,
  each of its small operations would compile a program of its own (docs/speed.md, "A cold run's compiles")."""
  mass, radius, gravity = ball_constants(model)

  def batched(fn, b):
    """``fn`` of each ball of ``b`` (leading dims), vmapped over them flattened."""
    lead = b.pos.shape[:-1]
    out = jax.vmap(fn)(jax.tree.map(lambda a: a.reshape(-1, 3), b))
    return jax.tree.map(lambda a: a.reshape(*lead, *a.shape[1:]), out)

  def flights(b):
    return to_plate(b, mass, radius, gravity, air, field, n_steps)

  def run(traj):
    ball = _spun(release(model, traj), spin, rpm, axis)
    return ball, batched(flights, ball), batched(flights, ball._replace(spin=jnp.zeros_like(ball.spin)))

  return jax.jit(run)


def _spun(ball: Ball, spin: str, rpm: float, axis: float) -> Ball:
  """``ball`` with the spin that ``pitch``'s ``spin`` names."""
  if spin == "none":
    return ball._replace(spin=jnp.zeros_like(ball.spin))
  if spin == "given":
    return ball._replace(spin=jnp.vectorize(lambda v: given_spin(v, rpm, axis), signature="(3)->(3)")(ball.vel))
  return ball


def ball_constants(model: Model) -> tuple[float, float, float]:
  """The ball's mass (kg) and radius (m), and gravity (m/s^2, down), from the model."""
  m = model.mj_model
  radius = float(m.geom_size[m.geom("ball").id, 0])
  return float(m.body_mass[m.site_bodyid[model.ball_site]]), radius, -float(m.opt.gravity[1])


class Aim(NamedTuple):
  """Where a pitch must cross the plate's front edge, and the flight it is judged by (``pitch``'s arguments).

  Attributes:
    target: None for the zone (any strike); else (plate_x, plate_z), metres in
      Statcast's catcher's view (to the catcher's right, above the plate's
      ground): the ball's centre within ``tolerance`` of it.
    tolerance: m.
    spin, rpm, axis, air, field: the flight's (``pitch``; field None: the model's).
  """

  target: tuple | None = None
  tolerance: float = 0.05
  spin: str = "model"
  rpm: float = 2300.0
  axis: float = 180.0
  air: Air = AIR
  field: Field | None = None


def target_of(spot, field: Field = FIELD) -> tuple:
  """A target (plate_x, plate_z) in m from a spot: a name of ``TARGETS`` or ``"X,Z"`` (m).

  Raises:
    ValueError: an unknown name, or a point more than a metre outside the zone.
  """
  bottom, top = field.zone
  named = {
    "middle": (0.0, (bottom + top) / 2),
    "low": (0.0, bottom + 0.1),
    "high": (0.0, top - 0.1),
    # Away from a right-handed batter, who stands on the catcher's left: toward the catcher's right.
    "low-away": (field.plate_width / 2 - 0.07, bottom + 0.1),
  }
  if spot in named:
    return named[spot]
  try:
    x, z = (float(v) for v in str(spot).split(","))
  except ValueError:
    raise ValueError(f"a target is one of {', '.join(named)} or X,Z (m), got {spot!r}") from None
  if not (abs(x) <= field.plate_width / 2 + 1.0 and bottom - 1.0 <= z <= top + 1.0):
    raise ValueError(f"the target {x:g},{z:g} m is more than a metre outside the zone: not a pitch")
  return x, z


def check_aim(aim: Aim):
  """Raises ``ValueError`` unless ``aim``'s spin, field, target and tolerance make sense."""
  if aim.spin not in SPINS:
    raise ValueError(f"spin must be one of {SPINS}, got {aim.spin!r}")
  if not (np.isfinite(aim.rpm) and aim.rpm >= 0):
    raise ValueError(f"the spin rate must be a number of rpm >= 0, got {aim.rpm!r}")
  field = FIELD if aim.field is None else aim.field
  check_field(field)
  if aim.target is not None:
    target_of(",".join(map(str, aim.target)), field)
  if not (np.isfinite(aim.tolerance) and aim.tolerance > 0):
    raise ValueError(f"the target's tolerance must be a distance > 0 (m), got {aim.tolerance!r}")


def miss(model: Model, q, qdot, ball_pos, ball_vel, aim: Aim):
  """How far (m) the ball released at state (q, qdot) (one rollout's end) misses ``aim``: 0 when it meets it.

  Traceable and smooth where it is not 0: a constraint term of the objective.
  """
  ball = _spun(Ball(ball_pos, ball_vel, _hand_spin(model, q, qdot)), aim.spin, aim.rpm, aim.axis)
  mass, radius, gravity = ball_constants(model)
  field = field_of(model) if aim.field is None else aim.field
  crossing = to_plate(ball, mass, radius, gravity, aim.air, field).pos[-1]
  if aim.target is None:
    return zone_miss(crossing, radius, field)
  tx, tz = aim.target
  d2 = (crossing[2] + tx) ** 2 + (crossing[1] + field.mound - tz) ** 2
  return jnp.maximum(jnp.sqrt(d2 + 1e-12) - aim.tolerance, 0.0)


def miss_from_state(model: Model, q, qdot, aim: Aim | None = None) -> float:
  """``miss`` of the ball released at a state (q, qdot) (rad, rad/s; any rollout's, MuJoCo C's too), in m;
  ``aim`` None: the zone."""
  q, qdot = (jnp.asarray(np.asarray(v, float), model.params.t_max.dtype) for v in (q, qdot))
  pos, vel = sim.ball_state(model, q, qdot)
  return float(miss(model, q, qdot, pos, vel, Aim() if aim is None else aim))


def check_field(field: Field):
  """Raises ``ValueError`` unless its distances are >= 0, the stride short of the plate and the zone in order."""
  for name in ("stride", "rubber_to_plate", "mound", "plate_width"):
    v = getattr(field, name)
    if not (np.isfinite(v) and v >= 0):
      raise ValueError(f"the field's {name} must be a distance >= 0 (m), got {v!r}")
  if not field.plate_x > 1.0:
    raise ValueError(f"the stride {field.stride} m leaves the plate {field.plate_x:.2f} m away: no flight")
  bottom, top = field.zone
  if not 0 <= bottom < top:
    raise ValueError(f"the zone must run from a height >= 0 up to a higher one (m), got {field.zone!r}")


def release(model: Model, traj: sim.Trajectory) -> Ball:
  """The ball at the rollout's end (release), with the hand's angular velocity, which the welded ball shares."""
  spin = jnp.vectorize(functools.partial(_hand_spin, model), signature="(n),(n)->(3)")
  return Ball(traj.ball_pos[..., -1, :], traj.ball_vel[..., -1, :], spin(traj.q[..., -1, :], traj.qdot[..., -1, :]))


def _hand_spin(model: Model, q, qdot):
  """The hand's angular velocity (3,) at state (q, qdot), (5,) arrays: the welded ball's spin."""
  return jnp.stack(chain.site_spin(model.tree, q, qdot))


def given_spin(vel, rpm, axis_deg):
  """A spin of ``rpm`` about the axis perpendicular to ``vel`` that Statcast's ``spin_axis`` (deg) names.

  Statcast's spin axis is the direction of the spin's movement in the
  catcher's view, 180 deg pure backspin (the ball lifts), 0 deg pure topspin,
  90 deg toward the catcher's right (``report``).  The spin is transverse (no
  gyro spin).
  """
  a = jnp.deg2rad(axis_deg - 180.0)
  # In the catcher's view the movement is (-sin a, cos a) (right, up); the catcher's right is the model's -z.
  move = jnp.stack([0.0 * a, jnp.cos(a), jnp.sin(a)])
  v_hat = vel / jnp.linalg.norm(vel)
  move = move - jnp.dot(move, v_hat) * v_hat
  move = move / jnp.linalg.norm(move)
  # w x v along the movement: w = |w| (v_hat x move).
  return rpm * RPM * jnp.cross(v_hat, move)


def fly(ball: Ball, mass: float, radius: float, gravity: float, x_end, n_steps: int, air: Air = AIR) -> Flight:
  """The flight of one ball (``jax.vmap`` it for a batch) from its position to ``x = x_end``, RK4 in x.

  Args:
    ball: the ball; ``ball.spin`` is its spin at release, which decays as
      ``exp(-t / air.spin_decay)``.
    mass, radius: the ball's (kg, m).
    gravity: g (m/s^2), down along -y.
    x_end: where the flight ends (m).
    n_steps: RK4 steps in x (static).
    air: the aerodynamics.

  Returns:
    The ``Flight``.
  """
  k = air.rho * np.pi * radius**2 / (2 * mass)
  a_lift, b_lift, c_lift = air.lift
  x0 = ball.pos[0]
  h = (x_end - x0) / n_steps

  def accel(t, v):
    w = ball.spin * jnp.exp(-t / air.spin_decay)
    speed = jnp.sqrt(jnp.sum(v**2))
    spin = jnp.sqrt(jnp.sum(w**2) + 1e-30)  # + tiny: the lift is smooth (zero) at no spin
    # K C_L |v|^2 (w x v) / (|w| |v|), with C_L = a S / (b + c S), S = r |w| / |v|.
    lift = k * a_lift * radius * speed * jnp.cross(w, v) / (b_lift * speed + c_lift * radius * spin)
    return jnp.array([0.0, -gravity, 0.0]) - k * air.drag * speed * v + lift

  def deriv(s):
    t, v = s[0], s[3:]
    vx = jnp.maximum(v[0], MIN_VX)  # a ball that does not reach is flagged, not divided by zero
    return jnp.concatenate([jnp.stack([1.0, v[1], v[2]]), accel(t, v)]) / vx

  def step(s, _):
    k1 = deriv(s)
    k2 = deriv(s + 0.5 * h * k1)
    k3 = deriv(s + 0.5 * h * k2)
    k4 = deriv(s + h * k3)
    s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s, s

  s0 = jnp.concatenate([jnp.zeros(1, ball.vel.dtype), ball.pos[1:], ball.vel])
  _, states = jax.lax.scan(step, s0, None, length=n_steps)
  states = jnp.concatenate([s0[None], states])
  x = x0 + h * jnp.arange(n_steps + 1, dtype=states.dtype)
  pos = jnp.stack([x, states[:, 1], states[:, 2]], axis=-1)
  return Flight(states[:, 0], pos, states[:, 3:], ball.vel[0] > MIN_VX)


def to_plate(ball: Ball, mass, radius, gravity, air: Air = AIR, field: Field = FIELD, n_steps=N_STEPS) -> Flight:
  """The flight of one ball from release to the plate's front edge (``fly``)."""
  return fly(ball, mass, radius, gravity, field.plate_x, n_steps, air)


# A ball that misses the zone (or its target) by at most this (m) is reported a strike: an optimum sits on its aim
# in the arithmetic that found it, and other arithmetic moves it by round-off (a 15 um miss seen); the objective's
# report tolerance of the aim constraint is this one (objective.REPORT_TOLERANCE).
STRIKE_TOLERANCE = 1e-3


def is_strike(reaches: bool, miss: float) -> bool:
  """A strike: the ball reaches the plate and misses the zone by at most ``STRIKE_TOLERANCE``."""
  return bool(reaches) and miss <= STRIKE_TOLERANCE


def zone_miss(crossing, radius: float, field: Field = FIELD):
  """How far (m) a ball crossing the plate's front edge at ``crossing`` (..., 3) passes outside the zone; 0: a strike.

  A strike is a ball any part of which passes through the zone's rectangle at
  the plate's front edge (a simplification of the rule book's prism): the
  ball's centre within ``radius`` of the rectangle.  Smooth where it is not 0.
  """
  height = crossing[..., 1] + field.mound
  bottom, top = field.zone
  out_z = jnp.maximum(jnp.abs(crossing[..., 2]) - field.plate_width / 2, 0.0)
  out_y = jnp.maximum(jnp.maximum(bottom - height, height - top), 0.0)
  d2 = out_z**2 + out_y**2
  # sqrt(d2) with a finite gradient at d2 = 0 (inside the rectangle, where the miss is 0 anyway).
  return jnp.maximum(jnp.sqrt(jnp.where(d2 > 0, d2, 1.0)) * (d2 > 0) - radius, 0.0)


def spin_axis(vel, spin):
  """Statcast's ``spin_axis`` (deg) of a spin (..., 3): the direction of its Magnus movement, w x v, in the
  catcher's view (180: pure backspin, 90: toward the catcher's right); the gyro part has none."""
  move = jnp.cross(spin, vel)
  right, up = -move[..., 2], move[..., 1]
  return (180.0 + jnp.rad2deg(jnp.arctan2(-right, up))) % 360.0


@functools.cache
def _reported(radius: float, field: Field):
  """``report``'s miss of the zone and spin axis as one jitted function of the crossing, velocity and spin (eagerly,
  a program for each of their operations)."""
  return jax.jit(lambda cross, vel, spin: (zone_miss(cross, radius, field), spin_axis(vel, spin)))


def report(p: Pitch) -> dict:
  """One pitch (a ``Pitch`` of a single rollout) as a baseball analyst reads it: Statcast's names and units
  beside SI ones.

  The break (Statcast's pfx) is the crossing against the spinless flight
  from release: the spin's movement over the whole flight, as Statcast
  measures it since Hawk-Eye (PITCHf/x measured it from 40 ft, about 1.8
  times less: docs/flight.md).
  """
  ball, flight, spinless = (
    jax.tree.map(lambda a: np.asarray(a, dtype=float), t) for t in (p.ball, p.flight, p.spinless)
  )
  field = p.field
  cross = flight.pos[-1]
  speed = float(np.linalg.norm(ball.vel))
  spin = float(np.linalg.norm(ball.spin))
  miss, axis = map(float, _reported(float(p.radius), _hashable(field))(cross, ball.vel, ball.spin))
  brk = cross - spinless.pos[-1]
  lowest = float(np.min(flight.pos[:, 1]) + field.mound)
  return {
    "reaches_plate": bool(flight.reaches),
    "in_the_air": lowest > p.radius,
    "strike": is_strike(flight.reaches, miss),
    "zone_miss_m": miss,
    "time_to_plate_s": float(flight.time[-1]),
    "plate_height_m": float(cross[1] + field.mound),
    "plate_lateral_m": float(cross[2]),
    "plate_speed_m_s": float(np.linalg.norm(flight.vel[-1])),
    "break_lateral_m": float(brk[2]),
    "break_vertical_m": float(brk[1]),
    "release_point_m": ball.pos.tolist(),
    "release_height_m": float(ball.pos[1] + field.mound),
    "extension_m": float(ball.pos[0] + field.stride),
    "release_speed_m_s": speed,
    "spin_rad_s": ball.spin.tolist(),
    # Statcast's fields (catcher's view: x to the catcher's right = -z, z up from the plate's ground).
    "release_speed": speed / MPH,
    "release_spin_rate": spin / RPM,
    "spin_axis": axis if spin > 0 else None,
    "release_extension": float(ball.pos[0] + field.stride) / FOOT,
    "release_pos_x": float(-ball.pos[2]) / FOOT,
    "release_pos_z": float(ball.pos[1] + field.mound) / FOOT,
    "plate_x": float(-cross[2]) / FOOT,
    "plate_z": float(cross[1] + field.mound) / FOOT,
    "pfx_x": float(-brk[2]) / INCH,
    "pfx_z": float(brk[1]) / INCH,
  }
