"""The same pitch stepped by MuJoCo C, with the MTG law evaluated in NumPy each step.

An independent check of ``pitchjax.sim`` (tests) and the baseline a user would
write without this package (benchmarks): ``mujoco.mj_step`` for Euler, and
``mujoco.mj_forward`` at each RK4 stage, on the same MJCF, with the torques of
``pitchjax.mtg`` rewritten here in plain NumPy from the paper's equations.
"""

import copy

import mujoco
import numpy as np

from pitchjax import paper
from pitchjax.model import JOINT_OMEGA_MAX, JOINT_T_MAX, JOINTS, MTG_JOINT, MTG_SIGN, Model

_JOINT = np.array([JOINTS.index(j) for j in MTG_JOINT])
_SIGN = np.array(MTG_SIGN)
_T_MAX = np.take(JOINT_T_MAX, _JOINT)
_OMEGA_MAX = np.take(JOINT_OMEGA_MAX, _JOINT)
_PASSIVE = np.array(paper.PASSIVE)


def _mean_activation(t0, dt, t_on, t_off):
  """Mean over [t0, t0 + dt] of the exact activation (n = 1)."""

  def integral(x, tau):  # integral of (1 - exp(-s / tau)) over s in [0, x], 0 for x <= 0
    x = np.maximum(x, 0.0)
    return x - tau * (1.0 - np.exp(-x / tau))

  rise = integral(t0 + dt - t_on, paper.T_ACT) - integral(t0 - t_on, paper.T_ACT)
  fall = integral(t0 + dt - t_off, paper.T_DEACT) - integral(t0 - t_off, paper.T_DEACT)
  return (rise - fall) / dt


def _force_velocity(w, w_max):
  r, tr, s = paper.SHAPE_R, paper.ECCENTRIC_TR, paper.SLOPE_S
  out = np.empty_like(w)
  con = w >= 0
  wc = np.minimum(w[con], w_max[con])
  out[con] = (w_max[con] - wc) / (w_max[con] + r * wc)
  we, wm = w[~con], w_max[~con]
  out[~con] = ((1 - tr) * wm + s * we * tr * (r + 1)) / ((1 - tr) * wm + s * we * (r + 1))
  return out


def torques(t0, dt, q, qdot, x):
  """Generalized torque (5,) over the step [t0, t0 + dt] for timing vector x (14,)."""
  t_on, t_off = x[:7], x[7:]
  fv = _force_velocity(_SIGN * qdot[_JOINT], _OMEGA_MAX)
  active = _SIGN * _T_MAX * _mean_activation(t0, dt, t_on, t_off) * fv
  tau = np.zeros(len(JOINTS))
  np.add.at(tau, _JOINT, active)
  k1, k2, k3, k4, th1, th2 = _PASSIVE.T
  return tau + k1 * np.exp(-k2 * (q - th1)) - k3 * np.exp(-k4 * (th2 - q)) - paper.DAMPING_C1 * qdot


def rollout(model: Model, x, n_steps: int, dt: float, integrator: str = "euler"):
  """Steps the MJCF with MuJoCo C from Table II's state.

  Args:
    model: the arm (its host ``mj_model`` is used).
    x: (14,) timing vector (s).
    n_steps: number of steps.
    dt: step (s).
    integrator: ``"euler"`` (``mj_step``) or ``"rk4"`` (torques at every stage).

  Returns:
    ``(q, qdot, ball_vel)`` at the end: joint angles (rad), velocities (rad/s) and
    the ball's world linear velocity (m/s) from ``mj_objectVelocity``.
  """
  m = copy.copy(model.mj_model)  # leaves the caller's timestep alone
  m.opt.timestep = dt
  d = mujoco.MjData(m)
  d.qpos[:], d.qvel[:] = model.q0, model.qdot0
  x = np.asarray(x, dtype=float)
  for k in range(n_steps):
    t = k * dt
    if integrator == "euler":
      d.qfrc_applied[:] = torques(t, dt, d.qpos, d.qvel, x)
      mujoco.mj_step(m, d)
    else:
      q, v = d.qpos.copy(), d.qvel.copy()
      dq, dv = np.zeros(len(JOINTS)), np.zeros(len(JOINTS))
      sum_q, sum_v = np.zeros(len(JOINTS)), np.zeros(len(JOINTS))
      for h, w in ((0.0, 1 / 6), (0.5, 1 / 3), (0.5, 1 / 3), (1.0, 1 / 6)):
        d.qpos[:], d.qvel[:] = q + h * dt * dq, v + h * dt * dv
        d.qfrc_applied[:] = torques(t, dt, d.qpos, d.qvel, x)
        mujoco.mj_forward(m, d)
        dq, dv = d.qvel.copy(), d.qacc.copy()
        sum_q += w * dq
        sum_v += w * dv
      d.qpos[:], d.qvel[:] = q + dt * sum_q, v + dt * sum_v
  mujoco.mj_forward(m, d)
  vel = np.zeros(6)
  mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, model.ball_site, vel, 0)
  return d.qpos.copy(), d.qvel.copy(), vel[3:]
