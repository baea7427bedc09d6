"""The fused tree dynamics (``pitchjax.chain``) against MuJoCo C and MJX."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import pitchjax
from pitchjax import chain, objective, sim

# float64: the same quantities as mj_forward in another order of arithmetic,
# observed to agree to 5e-14 of the largest acceleration; 1e-10 leaves a margin
# of 2000 and still catches a wrong term (gravity alone is 1e-1 of it).
_TOL_64 = 1e-10

# A tree unlike the arm's: branches, a body frame rotated off its parent's, a
# hinge anchored off its body's origin and axes off the coordinate axes, two
# hinges in one body, a massless body between two with mass, and armature.
_TREE = """
<mujoco>
  <option gravity="0.3 -9.81 1.2"/>
  <worldbody>
    <body pos="0.1 0.2 0.3" quat="0.9 0.1 0.3 0.2">
      <joint type="hinge" axis="0.3 0.9 0.1" pos="0.05 -0.02 0.1" armature="0.01" ref="0.2"/>
      <inertial pos="0.02 0.1 -0.03" quat="0.8 0.2 0.1 0.4" mass="2" diaginertia="0.03 0.02 0.01"/>
      <body pos="0 0.3 0.1">
        <joint type="hinge" axis="1 0 0"/>
        <joint type="hinge" axis="0 0.6 0.8" pos="0.01 0 0"/>
        <inertial pos="0 0.1 0" mass="1" diaginertia="0.01 0.01 0.002"/>
        <body pos="0 0.25 0" quat="0.7 0 0.7 0">
          <body pos="0.1 0 0">
            <joint type="hinge" axis="0 0 1"/>
            <inertial pos="0.05 0 0" mass="0.5" diaginertia="0.002 0.003 0.001"/>
            <site name="tip" pos="0.1 0.02 0"/>
          </body>
        </body>
      </body>
      <body pos="0 -0.1 0.2">
        <joint type="hinge" axis="0 1 0" pos="0 0 0.05"/>
        <inertial pos="0 0 0.1" mass="0.7" diaginertia="0.004 0.004 0.001"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def model_and_site(which):
  """``"arm"``: the packaged arm's MuJoCo model and the ball's site; ``"tree"``: ``_TREE``'s and its site."""
  if which == "arm":
    arm = pitchjax.load_model()
    m, site = arm.mj_model, arm.ball_site
  else:
    m, site = mujoco.MjModel.from_xml_string(_TREE), 0
  return m, site


def _mj_forward(m, q, qdot, tau, site):
  d = mujoco.MjData(m)
  d.qpos[:], d.qvel[:], d.qfrc_applied[:] = q, qdot, tau
  mujoco.mj_forward(m, d)
  jac = np.zeros((3, m.nv))
  mujoco.mj_jacSite(m, d, jac, None, site)
  return d.qacc.copy(), d.site_xpos[site].copy(), jac @ qdot


@pytest.mark.parametrize("which", ["arm", "tree"])
def test_forward_matches_mujoco_c(x64, which):
  m, site = model_and_site(which)
  tr = chain.tree(m, site)
  forward = jax.jit(lambda q, qdot, tau: chain.forward(tr, q, qdot, tau))
  rng = np.random.default_rng(0)
  for _ in range(10):
    q, qdot, tau = rng.normal(size=m.nv) * 2, rng.normal(size=m.nv) * 30, rng.normal(size=m.nv) * 50
    qacc, pos, vel = _mj_forward(m, q, qdot, tau, site)
    got = forward(q, qdot, tau)
    got_pos, got_vel = chain.site_state(tr, q, qdot)
    np.testing.assert_allclose(got, qacc, atol=_TOL_64 * np.abs(qacc).max())
    np.testing.assert_allclose(got_pos, pos, atol=_TOL_64)
    np.testing.assert_allclose(got_vel, vel, atol=_TOL_64 * np.abs(vel).max())


def test_rollout_matches_mjx(x64, paper_x, random_x):
  x = np.concatenate([paper_x[None], random_x])
  fused, generic = (sim.simulate(pitchjax.load_model(dynamics=d), x) for d in ("chain", "mjx"))
  for name, a, b in zip(fused._fields, fused, generic, strict=True):
    if b is None:  # the loads, not asked for (tests/test_loads.py compares both paths' with MuJoCo C)
      assert a is None, name
      continue
    np.testing.assert_allclose(a, b, atol=1e-9 * max(1.0, float(np.abs(b).max())), err_msg=name)


def test_jacobian_matches_mjx(x64):
  # The derivatives of the fused expression are those of MJX's stages
  # (tests/test_gradient.py checks the rollout's against finite differences).
  arm = pitchjax.load_model(dynamics="mjx")
  d0 = pitchjax.model.mjx().make_data(arm.mj_model)

  def generic(q, qdot, tau):
    return sim._forward(arm.mjx_model, d0.replace(qpos=q, qvel=qdot, qfrc_applied=tau)).qacc

  def fused(q, qdot, tau):
    return jnp.stack(chain.forward(arm.tree, q, qdot, tau))

  rng = np.random.default_rng(1)
  args = tuple(jnp.asarray(rng.normal(size=5) * s) for s in (1, 20, 50))
  # The fused expression is thousands of scalar operations: run eagerly, 4 s; compiled, 32 s.  MJX's
  # stages the other way round (50 s eagerly).
  jacobians = (jit(jax.jacfwd(f, argnums=(0, 1, 2)))(*args) for f, jit in ((fused, lambda f: f), (generic, jax.jit)))
  for a, b in zip(*jacobians, strict=True):
    np.testing.assert_allclose(a, b, atol=_TOL_64 * float(np.abs(b).max()))


def test_only_hinges():
  free = "<mujoco><worldbody><body><freejoint/><geom size='1'/></body></worldbody></mujoco>"
  m = mujoco.MjModel.from_xml_string(free)
  with pytest.raises(ValueError, match="hinge"):
    chain.tree(m, 0)


def test_unknown_dynamics_is_refused():
  with pytest.raises(ValueError, match="dynamics must be one of"):
    pitchjax.load_model(dynamics="warp")


def test_the_default_rollout_multiplies_no_matrices(arm, paper_x):
  # XLA computes a float32 matrix product in TensorFloat-32 on recent NVIDIA
  # GPUs (10-bit mantissa): the default rollout and its constraints have none.
  def program(model):
    n, dt = sim.steps(pitchjax.paper.DURATION, sim.DEFAULT_DT)

    def one(x):
      return objective.evaluate_trajectory(model, x, sim.rollout(model, x, n, dt))

    return str(jax.make_jaxpr(one)(jnp.asarray(paper_x, jnp.float32)))

  assert "dot_general" not in program(arm)
  assert "dot_general" in program(pitchjax.load_model(dynamics="mjx"))  # what the test would catch
