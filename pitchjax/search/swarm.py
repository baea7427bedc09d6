"""The swarm stage: ``Config.restarts`` particle swarms (MATLAB's rules, ``pitchjax.optim.pso``), each a unit.

Each generation is one batch of every particle of the swarms in flight,
``Config.parallel_swarms`` of them side by side; when a swarm stops, its slot
takes the next restart.  Swarm r draws from its own key, ``fold_in(key, r)``,
so its path does not depend on what runs beside it.  With
``Config.initial_sample`` each swarm starts as the best of that many random
timing vectors (MATLAB's ``InitialSwarmMatrix``).  A swarm's end is the best
point it evaluated by the paper's cost, whatever cost it searched
(``Config.penalty``).  With ``Config.search_loop == "device"`` the
generations loop inside ``lax.while_loop`` on the device instead, every swarm
at once (docs/speed.md, "The search loop on the device").
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from pitchjax.optim import pso
from pitchjax.search.run import OutOfBudget, numbered

# Generations of the loop on the device per call: the host sees progress and the budget between calls.
DEVICE_CHUNK = 25

_REASONS = {pso.MAX_ITERATIONS: "max iterations", pso.STALLED: "stall: relative change below FunctionTolerance"}


def batch(config, dim):
  """A generation of the swarms side by side."""
  return swarm_size(config, dim) * parallel_swarms(config)


def plan(config, dim, first):
  """The stage's line of the run's plan and the most rollouts it can take."""
  del first
  c = config
  sample = sample_size(c, dim)
  parallel = parallel_swarms(c)
  # Side by side, a slot's swarm may stop while the batch runs on for the others.
  per_swarm = sample + swarm_size(c, dim) * (max_iterations(c, dim) + 1)
  started = f", each the best of {sample} random timings" if sample else ""
  label = f"{c.restarts} swarm(s) of {swarm_size(c, dim)}{started}"
  return label, -(-c.restarts // parallel) * parallel * per_swarm


def swarm_size(config, dim):
  """``Config.swarm_size``, or MATLAB's default for ``dim`` variables."""
  return config.swarm_size or pso.default_swarm_size(dim)


def max_iterations(config, dim):
  """``Config.max_iterations``, or MATLAB's default for ``dim`` variables."""
  return config.max_iterations or pso.default_max_iterations(dim)


def parallel_swarms(config) -> int:
  """How many swarms run side by side: ``config.parallel_swarms`` (at most the restarts), or by default all restarts
  on an accelerator and one on a CPU.

  A GPU runs a batch of thousands in about the time of a hundred; a CPU runs
  no more rollouts per second in a larger batch (benchmarks/results/throughput.md).
  """
  if config.parallel_swarms is not None:
    return min(config.restarts, config.parallel_swarms)
  return 1 if jax.default_backend() == "cpu" else config.restarts


def sample_size(config, dim):
  """A swarm's initial sample: ``initial_sample`` rounded up to whole swarms (0 for MATLAB's uniform start)."""
  size = swarm_size(config, dim)
  return -(-config.initial_sample // size) * size


def names(config):
  """The restarts' unit names."""
  return numbered("pso", config.restarts)


def run(run, key, starts=None):
  """The swarms, ``parallel_swarms`` of them side by side; their ends (one point each), the best first."""
  del starts  # a swarm starts from its own sample
  c = run.config
  p = pso.DEFAULTS._replace(function_tolerance=c.function_tolerance)
  units = names(c)
  pending = [r for r in range(c.restarts) if units[r] not in run.finished]
  if c.search_loop == "device":
    yield from _on_device(run, key, pending, p)
  else:
    yield from _on_host(run, key, pending, p)
  return sorted((run.finished[n][0] for n in units), key=lambda xf: xf[1])


def _on_host(run, key, pending, p):
  c = run.config
  parallel = min(len(pending), parallel_swarms(c))
  slots = pending[:parallel]  # the restart each slot runs, None once it has no more to run
  queue = pending[parallel:]
  # Per slot: its swarm's start mark and its end, the best point by the paper's cost it has evaluated.
  started = []
  for r in slots:
    started.append((yield from _start(run, key, r, p)))
  if not slots:
    return
  firsts, marks, ends = (list(a) for a in zip(*started, strict=True))
  swarm_keys, state = _stack(firsts)
  generation = -1  # generation 0: the initial swarms
  while any(r is not None for r in slots):
    swarm_keys, k = _split(swarm_keys)
    x, state = _ask(k, state, p)
    ev, walled = yield from run.evaluate(x.reshape(-1, x.shape[-1]))
    state = _tell(state, x, ev.cost.reshape(x.shape[:2]), p)
    generation += 1
    flags = np.asarray(_exit_flag(state, c.max_stall_iterations, p))
    points = np.asarray(x)
    for i, (r, w) in enumerate(zip(slots, walled.reshape(x.shape[:2]), strict=True)):
      if r is None:
        continue
      ends[i] = min(ends[i], _argmin(points[i], w), key=lambda xf: xf[1])
      if flags[i] == pso.RUNNING:
        continue
      _done(run, r, int(flags[i]), int(state.iteration[i]), marks[i], ends[i])
      slots[i] = queue.pop(0) if queue else None
      if slots[i] is not None:
        first, marks[i], ends[i] = yield from _start(run, key, slots[i], p)
        swarm_keys, state = _put((swarm_keys, state), i, first)
    _record(run, generation)


# The swarms' states stacked, and one slot's replaced, each as one program: eager, every leaf's stack or update
# was a program of its own to compile (docs/speed.md, "A cold run's compiles").
@jax.jit
def _stack(trees):
  return jax.tree.map(lambda *a: jnp.stack(a), *trees)


@jax.jit
def _put(tree, i, new):
  return jax.tree.map(lambda a, b: a.at[i].set(b), tree, new)


def _record(run, generation):
  c = run.config
  done = sum(n in run.finished for n in names(c))
  run.record("pso", generation, f"pso, {done}/{c.restarts} swarms done" if c.restarts > 1 else None)


def _done(run, r, flag, iterations, mark, end):
  """Swarm r's stage, ended with exit flag ``flag`` after ``iterations``, and its unit's end (x, f)."""
  c = run.config
  # Its own rollouts (its sample's and its generations'): the batch also held the swarms beside it.
  dim = run.problem.dim
  rollouts = sample_size(c, dim) + swarm_size(c, dim) * (iterations + 1)
  name = names(c)[r]
  run.end(name, flag, _REASONS[flag], iterations, mark, end[1], rollouts)
  run.finish(name, [end])


def _start(run, key, r, p):
  """Swarm r's (key, state), its start mark and its end so far (the sample's best)."""
  c, problem = run.config, run.problem
  # A third key only for the sample: a uniform swarm draws what it always drew (same seed, same run).
  keys = jax.random.split(jax.random.fold_in(key, r), 3 if c.initial_sample else 2)
  mark = run.begin(names(c)[r])
  size = swarm_size(c, problem.dim)
  if c.initial_sample:
    initial, end = yield from _best_of_sample(run, keys[2], r, size)
  else:
    initial, end = None, (None, np.inf)
  init = pso.init(keys[1], problem.lower, problem.upper, size, max_iterations(c, problem.dim), p, initial)
  return (keys[0], init), mark, end


def _best_of_sample(run, key, r, size):
  """Swarm r's initial swarm: the best ``size`` of ``initial_sample`` random timing vectors (t_on <= t_off)."""
  x = run.problem.sample(key, sample_size(run.config, run.problem.dim))
  ev, walled = yield from run.evaluate(x)
  run.record("initial sample", r)
  return x[np.argsort(np.asarray(ev.cost), kind="stable")[:size]], _argmin(x, walled)


def _on_device(run, key, pending, p):
  """The restarts' swarms all at once, their generations looping on the device (``Config.search_loop``).

  The same swarms as the host's loop (each from its own key): the host sees
  them every ``DEVICE_CHUNK`` generations, for the progress, the budget and
  the best point; a swarm that has stopped rides along unchanged to the end
  of the loop (its rows are still evaluated: on a device a batch costs about
  the same whatever it holds).
  """
  c, units = run.config, names(run.config)
  started = []
  for r in pending:
    started.append((yield from _start(run, key, r, p)))
  if not started:
    return
  firsts, marks, ends = (list(a) for a in zip(*started, strict=True))
  keys, state = jax.tree.map(lambda *a: jnp.stack(a), *firsts)
  end_x = jnp.stack([state.x[i, 0] if x is None else jnp.asarray(x, state.x.dtype) for i, (x, _) in enumerate(ends)])
  end_f = jnp.asarray([f for _, f in ends], state.best_f.dtype)
  flags = jnp.full(len(pending), pso.RUNNING)
  loop = _device_loop(run.problem.device_costs(), p, c.max_stall_iterations)
  rows, generation = len(pending) * state.x.shape[1], -1
  while np.any(np.asarray(flags) == pso.RUNNING):
    n = DEVICE_CHUNK
    if c.budget is not None:
      n = min(n, int(c.budget - run.spent) // rows)
      if n <= 0:
        raise OutOfBudget(run.spent + rows)
    keys, state, flags, end_x, end_f, done = loop(keys, state, flags, end_x, end_f, n)
    run.rollouts += int(done) * rows
    generation += int(done)
    i = int(np.argmin(np.asarray(end_f)))
    if float(end_f[i]) < run.best_f:
      run.best_x, run.best_f = np.asarray(end_x[i], run.dtype), float(end_f[i])
    for i, r in enumerate(pending):  # the swarms that stopped in this chunk end their units now
      if int(flags[i]) != pso.RUNNING and units[r] not in run.finished:
        end = (np.asarray(end_x[i]), float(end_f[i]))
        _done(run, r, int(flags[i]), int(state.iteration[i]), marks[i], end)
    _record(run, generation)


def _argmin(x, f):
  """The (x, f) of the lowest of the values ``f`` (B,) at the points ``x`` (B, D)."""
  i = int(np.argmin(f))
  return np.asarray(x[i]), float(f[i])


@jax.jit
def _split(keys):
  """Each swarm's key, split: (the key it keeps, the key of this generation)."""
  pairs = jax.vmap(jax.random.split)(keys)
  return pairs[:, 0], pairs[:, 1]


# pso's functions over a stack of swarms, one per slot.
_ask = jax.jit(jax.vmap(pso.ask, in_axes=(0, 0, None)))
_tell = jax.jit(jax.vmap(pso.tell, in_axes=(0, 0, 0, None)))
_exit_flag = jax.jit(jax.vmap(pso.exit_flag, in_axes=(0, None, None)))


@functools.cache
def _device_loop(costs, p: pso.Params, max_stall: int):
  """Jitted: up to ``n`` PSO generations of a stack of swarms inside ``lax.while_loop``, ending early once every
  swarm has stopped; the keys, states, exit flags, each swarm's best point by the paper's cost and its cost, and the
  generations run.  ``costs``: ``objective.Problem.device_costs()``."""

  def generation(carry):
    keys, state, flags, end_x, end_f, done = carry
    keys, k = _split(keys)
    x, asked = _ask(k, state, p)
    search, walled = (c.reshape(x.shape[:2]) for c in costs(x.reshape(-1, x.shape[-1])))
    told = _tell(asked, x, search, p)
    running = flags == pso.RUNNING
    # A swarm that has stopped keeps its state (its rows were evaluated all the same).
    state = jax.tree.map(
      lambda new, old: jnp.where(running.reshape((-1,) + (1,) * (new.ndim - 1)), new, old), told, state
    )
    best = jnp.argmin(walled, axis=1)
    f = jnp.take_along_axis(walled, best[:, None], axis=1)[:, 0]
    better = running & (f < end_f)
    end_x = jnp.where(better[:, None], x[jnp.arange(x.shape[0]), best], end_x)
    end_f = jnp.where(better, f, end_f)
    flags = jnp.where(running, _exit_flag(state, max_stall, p), flags)
    return keys, state, flags, end_x, end_f, done + 1

  def loop(keys, state, flags, end_x, end_f, n):
    def more(carry):
      return jnp.any(carry[2] == pso.RUNNING) & (carry[-1] < n)

    return jax.lax.while_loop(more, generation, (keys, state, flags, end_x, end_f, jnp.asarray(0)))

  return jax.jit(loop)
