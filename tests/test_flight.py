"""The ball's flight: the vacuum parabola, a fine time-domain integration, the spin's movement, bad input."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pitchjax
from pitchjax import flight, objective, paper, solve, timings, upper_body

_ROOT = pathlib.Path(__file__).resolve().parents[1]

_MASS, _RADIUS, _G = flight.ball_constants(pitchjax.load_model())  # Table I's ball, the model's gravity


def _ball(speed=40.0, rpm=0.0, axis=180.0):
  """A ball released at 1.8 m above the mound, slightly down and to the left, spinning ``rpm`` about Statcast's axis."""
  pos = jnp.array([0.1, 1.55, 0.3])
  vel = speed * jnp.array([0.995, -0.09, -0.04]) / np.linalg.norm([0.995, -0.09, -0.04])
  return flight.Ball(pos, vel, flight.given_spin(vel, rpm, axis))


def _time_domain(ball, air, plate_x, dt=1e-5):
  """An independent reference: RK4 in time (NumPy, float64) until the ball passes ``plate_x``, then interpolated."""
  k = air.rho * np.pi * _RADIUS**2 / (2 * _MASS)
  a, b, c = air.lift
  w0 = np.asarray(ball.spin, float)

  def f(t, s):
    v, w = s[3:], w0 * np.exp(-t / air.spin_decay)
    speed, spin = np.linalg.norm(v), np.linalg.norm(w)
    cl = a * (_RADIUS * spin / speed) / (b + c * _RADIUS * spin / speed) if spin > 0 else 0.0
    lift = k * cl * speed**2 * np.cross(w, v) / (spin * speed) if spin > 0 else 0.0
    return np.concatenate([v, np.array([0, -_G, 0]) - k * air.drag * speed * v + lift])

  t, s = 0.0, np.concatenate([np.asarray(ball.pos, float), np.asarray(ball.vel, float)])
  while True:
    k1 = f(t, s)
    k2 = f(t + dt / 2, s + dt / 2 * k1)
    k3 = f(t + dt / 2, s + dt / 2 * k2)
    k4 = f(t + dt, s + dt * k3)
    nxt = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    if nxt[0] >= plate_x:
      u = (plate_x - s[0]) / (nxt[0] - s[0])
      return t + u * dt, s[:3] + u * (nxt[:3] - s[:3])
    t, s = t + dt, nxt


def test_without_air_the_flight_is_the_vacuum_parabola(x64):
  ball = _ball(rpm=2300.0, axis=210.0)  # spin without air moves nothing
  fl = flight.to_plate(ball, _MASS, _RADIUS, _G, flight.Air(rho=0.0))
  (x0, y0, z0), (vx, vy, vz) = np.asarray(ball.pos), np.asarray(ball.vel)
  t = (flight.FIELD.plate_x - x0) / vx
  np.testing.assert_allclose(fl.pos[-1], [flight.FIELD.plate_x, y0 + vy * t - _G * t**2 / 2, z0 + vz * t], atol=1e-6)
  assert float(fl.time[-1]) == pytest.approx(t, abs=1e-9) and bool(fl.reaches)


def test_the_flight_matches_a_fine_time_domain_integration(x64):
  ball = _ball(rpm=2300.0, axis=210.0)
  fl = flight.to_plate(ball, _MASS, _RADIUS, _G)
  t, crossing = _time_domain(ball, flight.AIR, flight.FIELD.plate_x)
  np.testing.assert_allclose(fl.pos[-1], crossing, atol=1e-3)
  assert abs(float(fl.time[-1]) - t) < 1e-4
  assert np.all(np.diff(np.asarray(fl.pos[:, 0])) > 0)  # the steps run toward the plate


def test_backspin_lifts_sidespin_breaks_and_a_fastball_rises_as_published():
  def pfx(axis, rpm=2300.0):
    """Statcast's pfx (in, catcher's view) of the 40 m/s ball: its crossing against the spinless ball's."""
    ball = _ball(rpm=rpm, axis=axis)
    d = (flight.to_plate(ball, _MASS, _RADIUS, _G).pos[-1] - _spinless(ball).pos[-1]) / flight.INCH
    return -float(d[2]), float(d[1])

  x, z = pfx(180.0)  # pure backspin: up, not sideways
  assert abs(x) < 0.5
  # MLB four-seam fastballs rise 15 to 16.5 in on average against a spinless ball, from release (PitchLogic, "What
  # are good metrics for coaching 4 seam fastballs": 15 in; noahtincher.com, "Horizontal and vertical break":
  # 16.5 in), at about 2300 rpm and 92-94 mph, part of their spin gyro spin that moves nothing. This 89 mph ball's
  # 2300 rpm are all transverse: at least the average, and at most half as much again (docs/flight.md).
  assert 15.0 < z < 25.0
  assert pfx(90.0)[0] > 10.0 and pfx(270.0)[0] < -10.0  # toward the catcher's right, then left
  assert pfx(0.0)[1] < -10.0  # topspin drops
  np.testing.assert_allclose(pfx(180.0, rpm=0.0), (0.0, 0.0), atol=1e-9)


def _spinless(ball):
  return flight.to_plate(ball._replace(spin=0 * ball.spin), _MASS, _RADIUS, _G)


def test_statcast_spin_axis_reads_back_the_given_one():
  vel = jnp.array([40.0, 0.0, 0.0])
  for axis in (30.0, 90.0, 180.0, 210.0, 300.0):
    assert float(flight.spin_axis(vel, flight.given_spin(vel, 2300.0, axis))) == pytest.approx(axis, abs=1e-3)
  assert float(jnp.linalg.norm(flight.given_spin(vel, 2300.0, 45.0))) == pytest.approx(2300 * flight.RPM, rel=1e-6)


def test_the_zone_counts_any_part_of_the_ball():
  r, f = _RADIUS, flight.FIELD
  mid = f.zone[0] + 0.3 - f.mound  # the model's y of a height in the zone
  crossing = jnp.array(
    [
      [f.plate_x, mid, 0.0],  # the middle
      [f.plate_x, mid, f.plate_width / 2 + r - 1e-4],  # the ball's edge over the plate's edge
      [f.plate_x, mid, f.plate_width / 2 + r + 0.1],  # 10 cm wide
      [f.plate_x, f.zone[0] - f.mound - r - 0.2, 0.0],  # 20 cm low
    ]
  )
  np.testing.assert_allclose(flight.zone_miss(crossing, r), [0.0, 0.0, 0.1, 0.2], atol=1e-6)
  grad = jax.grad(lambda c: flight.zone_miss(c, r))(crossing[0])
  assert np.all(np.isfinite(grad))


def test_a_pitch_of_the_model_reports_its_flight(arm, paper_x):
  traj = pitchjax.simulate(arm, paper_x[None], validate=False)
  p = flight.pitch(arm, traj)
  report = flight.report(jax.tree.map(lambda a: a[0] if isinstance(a, jax.Array) else a, p))
  assert report["release_speed"] == pytest.approx(np.linalg.norm(traj.ball_vel[0, -1]) / flight.MPH, rel=1e-6)
  assert report["release_extension"] * flight.FOOT == pytest.approx(report["extension_m"], rel=1e-6)
  assert report["strike"] == (report["zone_miss_m"] <= flight.STRIKE_TOLERANCE) and report["reaches_plate"]
  # The model's spin is the hand's angular velocity.
  assert report["release_spin_rate"] > 0
  none = flight.pitch(arm, traj, spin="none")
  np.testing.assert_allclose(none.flight.pos, none.spinless.pos, atol=1e-6)


@pytest.mark.parametrize(
  "kwargs, message",
  [
    ({"spin": "knuckle"}, "spin must be one of"),
    ({"spin": "given", "rpm": -5.0}, "spin rate"),
    ({"field": flight.Field(stride=-1.0)}, "stride"),
    ({"field": flight.Field(stride=17.5)}, "no flight"),
    ({"field": flight.Field(zone=(1.0, 0.5))}, "zone"),
  ],
)
def test_bad_flight_input_is_refused(arm, kwargs, message):
  with pytest.raises(ValueError, match=message):
    flight.pitch(arm, None, **kwargs)


def test_the_aim_is_a_constraint_term_of_the_objective_in_cm(arm, paper_x):
  best = timings.as_array(timings.load(_ROOT / "tests" / "data" / "optimum_27149.json"))
  x = np.stack([paper_x, np.asarray(best)])
  p = flight.pitch(arm, pitchjax.simulate(arm, x, validate=False))
  zone = objective.Problem(arm, aim=flight.Aim()).eval(x)
  np.testing.assert_allclose(zone.aim[:, 0], 100 * p.zone_miss, rtol=1e-4)
  assert not np.any(zone.feasible)  # neither pitch reaches the zone (docs/flight.md)
  # A target: the miss is the centre's distance from it, less the tolerance (catcher's view: x = -z).
  aimed = objective.Problem(arm, aim=flight.Aim(target=(0.1, 0.76), tolerance=0.05)).eval(x)
  cross = np.asarray(p.flight.pos[:, -1])
  want = np.hypot(-cross[:, 2] - 0.1, cross[:, 1] + flight.FIELD.mound - 0.76) - 0.05
  np.testing.assert_allclose(aimed.aim[:, 0], 100 * want, rtol=1e-4)
  assert np.all(objective.Problem(arm).eval(x).aim == 0)


@pytest.mark.parametrize(
  "overrides, message",
  [
    ({"objective": "fastest"}, "objective must be one of"),
    ({"target": "middle"}, "a target is for the strike objective"),
    ({"objective": "strike", "target": "outside"}, "a target is one of"),
    ({"objective": "strike", "target": "3,0.8"}, "more than a metre outside the zone"),
    ({"objective": "strike", "target_tolerance": 0.0}, "tolerance"),
  ],
)
def test_bad_objectives_and_targets_are_refused(overrides, message):
  with pytest.raises(ValueError, match=message):
    solve.Config(**overrides)
  assert flight.target_of("middle") == (0.0, sum(flight.FIELD.zone) / 2)


# The fastest strike of the strike search (benchmarks/results/strike_search/strike_p3_s0.json, seed 0 of the
# penalized search): it misses the zone by 15 um in this arithmetic.
_EDGE_STRIKE = {
  "t_on": [0.00415678508579731, 0.046496327966451645, 0.014231515116989613, 0.05999999865889549,
           0.017543243244290352, 0.0, 0.00022577529307454824],
  "t_off": [0.057178597897291183, 0.05999999865889549, 0.05974681302905083, 0.05999999865889549,
            0.05999999865889549, 0.04601290822029114, 0.05940413102507591],
}  # fmt: skip


def test_the_strike_flag_and_the_feasibility_verdict_agree(arm):
  x = np.concatenate([_EDGE_STRIKE["t_on"], _EDGE_STRIKE["t_off"]])
  report = flight.report(
    jax.tree.map(
      lambda a: a[0] if isinstance(a, jax.Array) else a,
      flight.pitch(arm, pitchjax.simulate(arm, x[None], validate=False)),
    )
  )
  ev = objective.Problem(arm, aim=flight.Aim()).eval(x[None])
  assert 0 < report["zone_miss_m"] <= flight.STRIKE_TOLERANCE  # on the zone's edge, a round-off outside it
  assert report["strike"] and bool(objective.feasible_within_tolerance(ev)[0])


def test_each_model_places_its_rubber(arm):
  """The paper's arm stands on the field's 1.5 m stride; the upper body's rubber lies 0.783 H - 0.30 m behind its
  lead hip (pitchjax.upper_body.RUBBER), H the athlete's, and the miss at the plate is judged from there."""
  assert flight.field_of(arm) == flight.FIELD
  a, b = upper_body.RUBBER
  for height in (paper.REFERENCE_HEIGHT, 1.90):
    body = pitchjax.load_model("upper-body", height=height)
    assert flight.field_of(body).stride == pytest.approx(a * height + b)
  ball = _ball()
  q, qdot = jnp.asarray(body.q0), jnp.zeros(len(body.joints))
  aim = flight.Aim(target=(0.0, 0.76), tolerance=0.01)
  own = flight.miss(body, q, qdot, ball.pos, ball.vel, aim)
  assert own == pytest.approx(flight.miss(body, q, qdot, ball.pos, ball.vel, aim._replace(field=flight.field_of(body))))
  farther = flight.miss(body, q, qdot, ball.pos, ball.vel, aim._replace(field=flight.FIELD))
  assert abs(float(farther) - float(own)) > 0.01  # 0.6 m more of flight: the ball drops lower
