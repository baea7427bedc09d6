"""Which timing matters most: the gradient of the ball's velocity with respect to the 14 timings.

At a solution, ``sensitivity`` differentiates the release ball speed and the
velocity toward the batter through the rollout (``pitchjax.sim.rollout``).
Its steps start at every switch, so the paper's exact law has a derivative:
moving a timing moves a step boundary.  It is one-sided where a timing sits on
a bound, on another switch (t_on == t_off) or on a point of the regular grid
(there by about RK4's error).  At an optimum the gradient of a timing at a
bound or on an active constraint need not vanish: its sign says which way the
bound holds the optimum back.
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pitchjax import paper, sim
from pitchjax import timings as timings_lib
from pitchjax.model import Model


class Sensitivity(NamedTuple):
  """Derivatives at one timing vector, ``pitchjax.timings`` order (seven t_on, then seven t_off).

  Attributes:
    speed: (14,) d(ball speed at release)/d(timing) (m/s per ms).
    vx: (14,) d(ball velocity toward the batter)/d(timing) (m/s per ms).
  """

  speed: np.ndarray
  vx: np.ndarray


@functools.cache
def _jacobian(model, n_steps, dt, integrator):
  def release(x, width):
    v = sim.rollout(model, x, n_steps, dt, integrator, width).ball_vel[-1]
    return jnp.stack([jnp.linalg.norm(v), v[0]])

  # Forward mode: 14 inputs; on the 2-core CPU it compiled in 25 s and ran in 80 ms,
  # reverse mode 118 s and 200 ms (objective.GRADIENT_MODES).
  return jax.jit(jax.jacfwd(release))


def sensitivity(
  model: Model,
  timings,
  *,
  width: float = 0.0,
  duration: float = paper.DURATION,
  dt: float = sim.DEFAULT_DT,
  integrator: str = sim.DEFAULT_INTEGRATOR,
  validate: bool = True,
) -> Sensitivity:
  """The release ball speed's and v_x's derivatives with respect to each timing.

  Args:
    model: the arm.
    timings: a ``Timings`` or a (14,) array (s).
    width: activation edge width (s) of the smoothed law, or 0, the default,
      for the paper's exact law (the derivative of the model itself; the
      smoothed law's differs from it by 3 to 50 % at the timings in
      docs/optimizers.md, gradients).
    duration, dt, integrator: the simulation, as for ``pitchjax.simulate``.
    validate: check the timings' values (finite, >= 0, t_on <= t_off); an
      optimizer's result may break t_on <= t_off (it is then infeasible), so
      pass False for one, as for ``pitchjax.simulate``.

  Returns:
    The derivatives, in m/s per ms.

  Raises:
    ValueError: bad timings, width or simulation settings.
  """
  if not (np.isfinite(width) and width >= 0):
    raise ValueError(f"width must be a finite number of seconds >= 0, got {width!r}")
  if integrator not in sim.INTEGRATORS:
    raise ValueError(f"integrator must be one of {sim.INTEGRATORS}, got {integrator!r}")
  x = timings_lib.as_array(timings)
  if validate:
    x = timings_lib.validate(x)
  if x.shape != (timings_lib.SIZE,):
    raise ValueError(f"one timing vector of {timings_lib.SIZE} numbers, got shape {x.shape}")
  n_steps, dt = sim.steps(duration, dt)
  dtype = model.params.t_max.dtype
  jac = np.asarray(_jacobian(model, n_steps, dt, integrator)(jnp.asarray(x, dtype), jnp.asarray(width, dtype)))
  return Sensitivity(speed=1e-3 * jac[0], vx=1e-3 * jac[1])
