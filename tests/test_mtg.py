"""The MTG laws against values worked out by hand from the paper's equations (section II.B)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pitchjax import model, mtg, paper

# Hand-worked values are given to 4-6 significant digits; float32 carries 7.
_TOL = 1e-5
# The smoothed law's L1 distance to the exact one is 2 ln 2 width per edge;
# a quadrature on a 1e-7 s grid resolves it to about 1 %.
_L1_TOL = 0.02

T_ON, T_OFF = 0.010, 0.030


@pytest.mark.parametrize(
  "t, expected",
  [
    (T_ON - 1e-9, 0.0),  # before onset
    (T_ON + paper.T_ACT, 1 - math.exp(-1)),  # one activation time constant in: 0.632121
    (T_ON + 5 * paper.T_ACT, 1 - math.exp(-5)),  # 0.993262
    (0.5 * (T_ON + T_OFF), 1.0),  # fully on
    (T_OFF + paper.T_DEACT, math.exp(-1)),  # one deactivation constant after offset: 0.367879
    (T_OFF + 1e-3, 0.0),  # off again
  ],
)
def test_activation_branches(t, expected):
  with jax.enable_x64(True):  # nanosecond offsets from 10 ms need float64
    assert float(mtg.activation(t, T_ON, T_OFF)) == pytest.approx(expected, abs=1e-9)


def test_activation_exponent_n():
  with jax.enable_x64(True):
    assert float(mtg.activation(T_ON + paper.T_ACT, T_ON, T_OFF, n=2)) == pytest.approx((1 - math.exp(-1)) ** 2)


def test_never_on_when_t_on_equals_t_off():
  # Table IV's E.FLX: t_on = t_off = 0.  Only a nanosecond transient (t_act < t_deact) survives.
  t = np.linspace(1e-6, paper.DURATION, 500)
  assert np.all(np.abs(mtg.activation(t, 0.0, 0.0)) < 1e-6)


@pytest.mark.parametrize("width", [1e-3, 1e-4, 1e-5])
def test_smooth_activation_converges(width):
  with jax.enable_x64(True):
    t = jnp.arange(0, paper.DURATION, 1e-7)
    l1 = jnp.sum(jnp.abs(mtg.smooth_activation(t, T_ON, T_OFF, width) - mtg.activation(t, T_ON, T_OFF))) * 1e-7
    assert float(l1) == pytest.approx(4 * math.log(2) * width, rel=_L1_TOL)  # 2 ln 2 width per edge


@pytest.mark.parametrize(
  "omega, expected",
  [
    (0.0, 1.0),
    (20.0, 40.0 / 90.0),  # (60 - 20) / (60 + 1.5 * 20)
    (60.0, 0.0),  # omega_max
    (75.0, 0.0),  # above omega_max
    (-10.0, 105.0 / 80.0),  # (-30 - 75) / (-30 - 50): corrected eccentric branch
    (-6.0, 75.0 / 60.0),  # the printed formula's pole; finite here
    (-1e7, 1.5),  # tends to T_r
  ],
)
def test_torque_velocity_branches(omega, expected):
  assert float(mtg.torque_velocity(omega, paper.OMEGA_MAX_ARM)) == pytest.approx(expected, rel=_TOL, abs=_TOL)


def test_torque_velocity_slopes_at_zero():
  with jax.enable_x64(True):
    h = 1e-6
    w = paper.OMEGA_MAX_ARM
    concentric = (mtg.torque_velocity(h, w) - 1) / h
    eccentric = (1 - mtg.torque_velocity(-h, w)) / h
    assert float(concentric) == pytest.approx(-(1 + paper.SHAPE_R) / w, rel=1e-4)
    assert float(eccentric) == pytest.approx(paper.SLOPE_S * float(concentric), rel=1e-4)


@pytest.mark.parametrize(
  "joint, q, expected",
  [
    (0, 0.0, -0.0409799),  # 5.57 e^(-2.02*0.868) - 5.56 e^(-1.97*0.868)
    (2, math.radians(160), -2.106274),  # 6 e^(-6*(2.7925+1.521)) - 6 e^(-6*(2.967-2.7925))
    (3, 0.093, 3.55),  # at theta1 the lower term is k1; the upper one is 0.39 e^(-17.7) ~ 0
    (4, 1.313, -1.003206),  # at theta2 the upper term is k3 = 1.01; lower 1.74 e^(-2.01*2.759)
  ],
)
def test_passive_torque_table_iii(joint, q, expected):
  k = paper.PASSIVE[joint]
  assert float(mtg.passive_torque(q, 0.0, *k)) == pytest.approx(expected, rel=_TOL)
  # Damping c1 = 0.1 N m s/rad: 10 rad/s adds -1 N m.
  assert float(mtg.passive_torque(q, 10.0, *k)) == pytest.approx(expected - 1.0, rel=_TOL)


# Per joint, the paper's maximum isometric torque (N m) (section II.B).
_JOINT_T_MAX = (paper.T_MAX_TRUNK, paper.T_MAX_SHOULDER, paper.T_MAX_SHOULDER, paper.T_MAX_ELBOW, paper.T_MAX_WRIST)


def test_joint_torques_maps_mtgs_to_joints():
  definition = model.PAPER
  params = model.mtg_params(definition)
  q = jnp.asarray(np.deg2rad(definition.q0_deg), jnp.float32)
  qdot = jnp.zeros(5)
  passive = mtg.passive_torque(q, qdot, *params.passive.T)
  np.testing.assert_array_equal(model.joint_t_max(definition), _JOINT_T_MAX)  # each joint's limit, its MTGs' largest
  for i, name in enumerate(definition.mtgs):
    activation = jnp.where(jnp.arange(7) == i, 1.0, 0.0)  # MTG i alone on
    tau, torques = map(np.asarray, mtg.joint_torques(params, activation, q, qdot))
    j = definition.joints.index(definition.mtg_joint[i])
    expected = definition.mtg_sign[i] * _JOINT_T_MAX[j]  # isometric (qdot = 0), fully on
    assert float(torques[i]) == pytest.approx(expected, rel=_TOL), name
    np.testing.assert_allclose(np.delete(torques, i), 0.0, atol=_TOL)
    np.testing.assert_allclose(tau - passive, np.eye(5)[j] * expected, rtol=_TOL, atol=1e-3)


def test_no_nan_for_extreme_finite_inputs():
  params = model.mtg_params(model.PAPER)

  def total(q, qdot, t_on, t_off, dt, width):
    exact = mtg.activation(0.02 + dt / 2, t_on, t_off)
    a = jnp.where(width > 0, mtg.smooth_activation(0.02, t_on, t_off, jnp.where(width > 0, width, 1.0)), exact)
    tau, torques = mtg.joint_torques(params, a, q, qdot)
    return sum(tau) + sum(torques)

  grad = jax.grad(total, argnums=(0, 1, 2, 3, 4, 5))
  for scale in (0.0, 1e-3, 1.0, 1e3):
    for dt, width in ((5e-4, 0.0), (0.0, 0.0), (5e-4, 1e-4)):
      q = jnp.array([1.0, -1.0, 1.0, -1.0, 1.0]) * scale * 100
      qdot = jnp.array([-1.0, 1.0, -1.0, 1.0, -1.0]) * scale * 1e4
      t_on = jnp.full(7, 0.02) * scale
      t_off = jnp.full(7, 0.02) * scale
      args = (q, qdot, t_on, t_off, jnp.asarray(dt), jnp.asarray(width))
      assert np.isfinite(float(total(*args)))
      for g in grad(*args):
        assert np.all(np.isfinite(g))
  for omega in (-1e9, -6.0, 0.0, 60.0, 1e9):
    assert np.isfinite(float(jax.grad(mtg.torque_velocity)(omega, 60.0)))
