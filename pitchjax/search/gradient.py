"""The gradient stage: the augmented Lagrangian (``pitchjax.optim.gradient``) from K starts at once, one unit.

It descends ``-v_x`` under every constraint function of the problem
(``objective.Evaluation.constraints``: the range of motion, the torque limits,
the load limits, the aim and the timing order, each ``g <= 0``), with the derivatives of the rollout
(``Problem.linearize``): the exact law's by default (``Config.width`` 0), or
the smoothed law's.  Each step asks for the line search's points (values
only: rollouts), then for the linearization of the points it moved to.  The
starts: the best ``Config.starts`` of what the stage before it ended at, one
per basin; first, the sample stage's (the best of ``Config.initial_sample``
random timing vectors, as a swarm starts), or random ones without a sample.  Each start's end is
the best point of its descent by the paper's cost, so that the stage is
judged, and hands on, by the objective every stage is judged by.
"""

import jax
import numpy as np

from pitchjax import objective
from pitchjax.optim import gradient
from pitchjax.search import sample
from pitchjax.search.run import distinct


def plan(config, dim, first):
  """The stage's line of the plan and its most rollout-equivalents (a linearization at ``Config.gradient_price``)."""
  if first and config.initial_sample:
    label, rollouts = sample.plan(config, dim, first)
    more_label, more = plan(config, dim, False)
    return f"{label}, then {more_label}", rollouts + more
  steps = config.starts * config.gradient_iterations
  trials = steps * len(gradient.DEFAULTS.ratios)
  linearizations = config.starts + steps
  if config.width:  # the line search linearizes its points, and each step's point is rolled out by the exact law
    linearizations, trials = linearizations + trials, steps
  label = f"the augmented Lagrangian from {config.starts} start(s), {config.gradient_iterations} steps"
  return label, trials + int(np.ceil(config.gradient_price * linearizations))


def batch(config, dim):
  """A line search of every start (the exact law's), or with ``Config.width`` the steps' points."""
  del dim
  return config.starts * (1 if config.width else len(gradient.DEFAULTS.ratios))


def run(run, key, starts=None):
  """The descents' ends, one per start, the best first."""
  c, problem = run.config, run.problem
  if starts is None and c.initial_sample:
    starts = yield from sample.run(run, key)
  if starts is None:
    x0 = problem.sample(jax.random.fold_in(key, 2), c.starts)
  else:
    x0 = np.stack([x for x, _ in distinct(starts, c.starts, problem.duration)])
  return (yield from run.unit("gradient", lambda: _descend(run, x0)))


def _descend(run, x0):
  """The descents from the starts ``x0`` (K, D) as one batch: each start's best point by the paper's cost."""
  c, problem = run.config, run.problem
  width, dim = c.width, problem.dim
  mark = run.begin("gradient")
  lin = yield from run.linearize(x0, width)
  state = gradient.init(x0, problem.lower, problem.upper, lin.evaluation.constraints.shape[-1])
  state = _linearized(state, lin)
  ends = [(np.asarray(x), np.inf) for x in x0]
  if width == 0:
    ends = _better(ends, x0, objective.walled_cost(lin.evaluation, c.cost))
  for it in range(c.gradient_iterations):
    trials = np.asarray(gradient.trials(state))
    k, a = trials.shape[:2]
    flat = trials.reshape(k * a, dim)
    if width == 0:  # the line search's values are rollouts of the exact law, ranked like any other
      ev, walled = yield from run.evaluate(flat)
      ends = _better(ends, trials, walled.reshape(k, a))
    else:
      ev = (yield from run.linearize(flat, width)).evaluation
    vx, g = (np.asarray(v).reshape(k, a, -1) for v in (ev.ball_velocity[..., :1], ev.constraints))
    state = gradient.accept(state, -vx[..., 0], g)
    x = np.asarray(gradient.points(state))
    lin = yield from run.linearize(x, width)
    state = _linearized(state, lin)
    if width == 0:
      ends = _better(ends, x, objective.walled_cost(lin.evaluation, c.cost))
    else:  # the smoothed law's points are ranked by the exact law
      _, walled = yield from run.evaluate(x)
      ends = _better(ends, x, walled)
    run.record("gradient", it + 1)
  best = min(f for _, f in ends)
  run.end("gradient", 0, "max iterations", c.gradient_iterations, mark, best)
  return sorted(ends, key=lambda xf: xf[1])


def _linearized(state, lin):
  d_vx, d_g = np.asarray(lin.d_vx), np.asarray(lin.d_constraints)
  vx = np.asarray(lin.evaluation.ball_velocity)[:, 0]
  return gradient.linearized(state, -vx, -d_vx, np.asarray(lin.evaluation.constraints), d_g)


def _better(ends, x, walled):
  """Each start's end: its best point so far by the paper's cost, given points ``x`` (K, ..., D) and costs (K, ...)."""
  x, walled = np.asarray(x).reshape(len(ends), -1, x.shape[-1]), np.asarray(walled).reshape(len(ends), -1)
  out = []
  for (xe, fe), xs, fs in zip(ends, x, walled, strict=True):
    i = int(np.argmin(fs))
    out.append((xs[i], float(fs[i])) if fs[i] < fe else (xe, fe))
  return out
