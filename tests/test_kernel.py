"""The search's rollout as one Pallas kernel (in Pallas's interpreter here) against XLA's; its lowering for a GPU."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pitchjax
from pitchjax import kernel, objective, solve, timings

_ROOT = pathlib.Path(__file__).resolve().parents[1]


def _points(n_random):
  """Table IV's timings, the best known optimum (feasible) and random valid ones, (2 + n_random, 14)."""
  paper = timings.as_array(pitchjax.paper_timings())
  best = timings.as_array(timings.load(_ROOT / "tests" / "data" / "optimum_27149.json"))
  return np.concatenate([np.stack([paper, best]), np.asarray(timings.random_valid(3, n_random))])


def test_the_kernel_evaluates_as_xlas_rollout_does(x64):
  arm = pitchjax.load_model()
  # Two blocks, the second padded, split over the CPU devices; many random points break the ROM and torque limits,
  # by amounts that read each joint's extremes and peaks.
  x = _points(kernel.BLOCK + 3)
  xla, pallas = objective.Problem(arm).eval(x), objective.Problem(arm, kernel="pallas").eval(x)
  # The optimum (on its limits to within the report's tolerance); Table IV breaks the torque limits.
  assert objective.feasible_within_tolerance(pallas)[1] and not objective.feasible_within_tolerance(pallas)[0]
  for name in ("rom", "torque"):
    assert np.mean(np.asarray(getattr(pallas, name))[2:].max(axis=1) > 0) > 0.25
  for name in objective.Evaluation._fields:
    np.testing.assert_allclose(getattr(pallas, name), getattr(xla, name), rtol=1e-10, atol=1e-10, err_msg=name)
  # A band at release, each row its own: the even rows hold the elbow in it, the odd ones nothing.
  band = {"elbow": (60.0, 90.0)}
  held, free = objective.release_bounds(arm.definition, band), objective.free_bands(arm.definition)
  rows = np.where((np.arange(len(x)) % 2 == 0)[:, None, None], held, free)
  xla, pallas = (
    objective.Problem(arm, release_limits=band, kernel=k).eval(x, release_bands=rows) for k in ("xla", "pallas")
  )
  release = np.asarray(pallas.release)
  assert np.mean(release[::2].max(axis=1) > 0) > 0.25 and np.all(release[1::2] == 0)
  for name in objective.Evaluation._fields:
    np.testing.assert_allclose(getattr(pallas, name), getattr(xla, name), rtol=1e-10, atol=1e-10, err_msg=name)


@pytest.mark.parametrize(
  "kwargs, message",
  [
    (dict(kernel="triton"), "kernel must be one of"),
    (dict(kernel="pallas", load_limits={"elbow_varus": 60.0}), "no load limits"),
    (dict(kernel="pallas", parameters=("t_max",)), "no parameters"),
  ],
)
def test_a_problem_refuses_what_the_kernel_cannot_compute(arm, kwargs, message):
  with pytest.raises(ValueError, match=message):
    objective.Problem(arm, **kwargs)


def test_the_kernel_needs_the_chain():
  with pytest.raises(ValueError, match="chain dynamics"):
    objective.Problem(pitchjax.load_model(dynamics="mjx"), kernel="pallas")


def test_a_config_refuses_load_limits_with_the_kernel():
  with pytest.raises(ValueError, match="no load limits"):
    solve.Config(kernel="pallas", load_limits={"elbow_varus": 60.0})


@pytest.mark.parametrize("name", ["paper", "upper-body"])
def test_the_kernel_lowers_for_a_gpu_through_triton(name):
  # Pallas lowers a kernel to Triton's IR in Python, with no GPU: what failed on the H200 (a weak float literal beside
  # a boolean given the boolean's type, docs/speed.md) fails here too, before any GPU is at hand.
  model = pitchjax.load_model(name)
  problem = objective.Problem(model)
  run = kernel.summaries(model, problem.n_steps, problem.dt, problem.integrator, interpret=False)
  x = jnp.asarray(timings.random_valid(0, kernel.BLOCK, len(model.mtgs), problem.duration))  # the model's precision
  lowered = jax.jit(run).trace(x).lower(lowering_platforms=("cuda",))
  assert "@__gpu$xla.gpu.triton" in lowered.as_text()  # the kernel as XLA's Triton call
