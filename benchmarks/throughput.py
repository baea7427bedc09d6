"""Rollouts per second of the batched rollout, against two MuJoCo C baselines run alongside.

Baselines, on the same MJCF and in the same run:
* "C + Python torques": ``pitchjax.reference.rollout`` with the default
  integrator, the torque law in NumPy every stage: what a user would write
  without this package;
* "bare mj_step": ``mujoco.mj_step`` as many times as the default rollout
  evaluates the dynamics (4 per RK4 step), no torques: the floor for C.

The rollout is ``objective.Problem.eval`` (what the optimizers call: the
rollout, the constraint penalties, the batch split over the local devices),
with each of ``--dynamics`` (``pitchjax.load_model``'s choice: ``chain``, the
default, or ``mjx``).  Compile time is reported apart from the steady-state
time.  Then, for each, one whole PSO generation (ask, the swarm's rollouts,
tell) of a swarm of ``--swarm``, and for the chain the same in the loop on
the device (``Config.search_loop="device"``); with ``--pallas``, the chain's
batches and generations again by the Pallas kernel (``Problem(kernel="pallas")``,
``pitchjax.kernel``; a GPU's: off one it runs in Pallas's interpreter).  Last, what the 14 steps that start at the
switches cost: the default rollout against the same program with 14 fewer
regular steps (as many steps as the regular grid alone), interleaved; RK4's
stages written out against scanned (``objective.UNROLL_STAGES_ON``); and
what the constraints beyond the paper's cost: the objective with a limit on
the elbow's varus moment (which computes every joint load at every
evaluation), the strike objective (the ball's flight to the plate at every
rollout) and athletes side by side (every row scaling the model by its own
factors), against the plain one, same batch, interleaved; ``--constraints-only``
measures just these, ``--no-extras`` none of the three.  Every batch is
padded to ``devices.padded_size`` (a batch of 1 costs what one of 8 does on
two CPU devices).

    python benchmarks/throughput.py [--batches 1,8,64,512,2048] [--mjx-batches 64,512] [--swarm 100]
        [--switch-batch 512] [--constraints-only | --no-extras] [--pallas] [--out benchmarks/results/throughput.md]

On a GPU (issue 23), the small and the large batch, the generation of 100 both ways, and the kernel:

    python benchmarks/throughput.py --no-extras --pallas --batches 100,100000 --mjx-batches '' --swarm 100
"""

import argparse
import time

import jax
import jax.numpy as jnp
import mujoco

import pitchjax
from pitchjax import athlete, devices, flight, model, objective, reference, results, timings
from pitchjax.optim import pso
from pitchjax.search import swarm

_STAGES = {"euler": 1, "rk4": 4}


def _generation_time(problem, swarm_size, repeats=20):
  """Wall time of one whole PSO generation (ask, the swarm's rollout, tell), as ``pitchjax.optimize`` runs it."""
  state = pso.init(jax.random.key(0), problem.lower, problem.upper, swarm_size, 1000)
  keys = iter(jax.random.split(jax.random.key(1), repeats + 1))

  def generation():
    nonlocal state
    x, state = pso.ask(next(keys), state)
    state = pso.tell(state, x, problem.eval(x).cost)
    jax.block_until_ready(state)

  generation()  # compiles
  return results.best_of(generation, repeats)


def _device_generation_time(problem, swarm_size, repeats=5):
  """Wall time of one PSO generation in the device loop (``Config.search_loop="device"``): a call of
  ``swarm.DEVICE_CHUNK`` generations inside ``lax.while_loop``, divided by them."""
  state = jax.tree.map(lambda a: a[None], pso.init(jax.random.key(0), problem.lower, problem.upper, swarm_size, 10**6))
  carry = (jax.random.split(jax.random.key(1), 1), state, jnp.full(1, pso.RUNNING))
  carry += (state.x[:, 0], jnp.full(1, jnp.inf, state.best_f.dtype))
  loop = swarm._device_loop(problem.device_costs(), pso.DEFAULTS, 10**6)  # no stall: every call runs the chunk

  def chunk():
    jax.block_until_ready(loop(*carry, swarm.DEVICE_CHUNK))

  chunk()  # compiles
  return results.best_of(chunk, repeats) / swarm.DEVICE_CHUNK


def _interleaved(problems, batch, repeats=5):
  """Each problem's time (s) for one batch of ``batch`` random timings: compiled first, then best of ``repeats``."""
  x = timings.random_valid(batch, batch)
  runs = [lambda p=problem: jax.block_until_ready(p.eval(x)) for problem in problems]
  for run in runs:
    run()  # compiles
  return results.best_interleaved(runs, repeats)


def _switch_steps_cost(arm, batch):
  """((steps, s), (steps, s)): the default rollout's batch time, and that of one with 14 fewer regular steps.

  The second has as many steps as the regular grid alone had before the steps
  started at every switch: their ratio is what the 14 added steps cost.
  """
  default = objective.Problem(arm)
  fewer = objective.Problem(arm, dt=default.duration / (default.n_steps - arm.n_timings))
  times = _interleaved((default, fewer), batch)
  return tuple((p.n_steps + arm.n_timings, t) for p, t in zip((default, fewer), times, strict=True))


def _stages_cost(arm, batch) -> str:
  """The line that says what RK4's stages written out cost against scanned: the search's program, chain."""
  problem = objective.Problem(arm)
  *inputs, _ = problem._inputs(timings.random_valid(batch, batch), None)  # the batch as Problem.eval shards it
  runs, compiles = [], []
  for unroll in (True, False):
    args = (arm, problem.n_steps, problem.dt, problem.integrator, problem.cost, (), None, False, unroll)
    t0 = time.perf_counter()
    compiled = objective._evaluator.__wrapped__(*args).lower(*inputs).compile()
    compiles.append(time.perf_counter() - t0)
    runs.append(lambda compiled=compiled: jax.block_until_ready(compiled(*inputs)))
  unrolled, scanned = results.best_interleaved(runs, 5)
  return (
    f"RK4's four stages (chain, batch {batch}, the search's program, best of 5 each, interleaved): written out "
    f"{unrolled * 1e3:.2f} ms (compiled in {compiles[0]:.1f} s), scanned {scanned * 1e3:.2f} ms ({compiles[1]:.1f} s): "
    f"written out runs at {scanned / unrolled:.2f}x the speed; `Problem` writes them out on "
    f"{', '.join(objective.UNROLL_STAGES_ON)} (`objective.UNROLL_STAGES_ON`), here: "
    f"{'yes' if jax.default_backend() in objective.UNROLL_STAGES_ON else 'no'}."
  )


def _constraint_costs(arm, batch) -> list[str]:
  """The lines that say what a load limit, the strike objective and athletes side by side cost per rollout, against
  the plain objective."""
  # What an athlete changes (pitchjax.athlete): every segment, the hips, T_max and the passive torques.
  values = model.segment_values(arm.definition, arm.mj_model)
  athlete_parameters = tuple(sorted(athlete.Athlete(height=1.9, mass=95.0).factors(values)))
  plain, limited, strike, athletes = (
    objective.Problem(arm),
    objective.Problem(arm, load_limits={"elbow_varus": 100.0}),
    objective.Problem(arm, aim=flight.Aim()),
    objective.Problem(arm, parameters=athlete_parameters),
  )
  plain_s, limited_s, strike_s, athletes_s = _interleaved((plain, limited, strike, athletes), batch)
  return [
    f"A load constraint (chain, batch {batch}, best of 5 each, interleaved): the objective with a "
    f"limit on the elbow's varus moment (computed at every evaluation, after the scan: docs/loads.md), "
    f"{limited_s * 1e3:.2f} ms, the plain objective {plain_s * 1e3:.2f} ms: {limited_s / plain_s:.3f}x per rollout.",
    "",
    f"The strike objective (same run): the ball's flight to the plate after every rollout ({flight.N_STEPS} "
    f"RK4 steps in x: docs/flight.md), {strike_s * 1e3:.2f} ms: {strike_s / plain_s:.3f}x per rollout.",
    "",
    f"Athletes side by side (same run): every row scaling the model by its own factors on the "
    f"{len(athlete_parameters)} parameters an athlete changes (`Problem(parameters=...)`, docs/athletes.md), "
    f"{athletes_s * 1e3:.2f} ms: {athletes_s / plain_s:.3f}x per rollout.",
  ]


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--batches", default="1,8,64,512", help="batch sizes of the default dynamics (chain)")
  parser.add_argument("--mjx-batches", default="64,512", help="batch sizes of MJX's dynamics ('' for none)")
  parser.add_argument("--out", default="benchmarks/results/throughput.md")
  parser.add_argument("--swarm", type=int, default=100, help="swarm size of the timed PSO generation")
  parser.add_argument("--switch-batch", type=int, default=512, help="batch of the switch steps' and constraints' cost")
  parser.add_argument("--constraints-only", action="store_true", help="measure only what the constraints cost")
  parser.add_argument("--no-extras", action="store_true", help="the batches and the generation only")
  parser.add_argument(
    "--pallas", action="store_true", help="the chain's batches by the Pallas kernel too (off a GPU, its interpreter)"
  )
  args = parser.parse_args()
  arm = pitchjax.load_model()
  constraints = [] if args.no_extras else _constraint_costs(arm, args.switch_batch)
  if args.constraints_only:
    title = "# What the constraints cost (benchmarks/throughput.py --constraints-only)"
    results.write_table(args.out, [title, "", results.header(), "", *constraints])
    return
  problem = objective.Problem(arm)
  n_steps = problem.n_steps + arm.n_timings  # the regular steps and one from each switch
  evals = n_steps * _STAGES[problem.integrator]

  x1 = timings.random_valid(0, 1)[0]
  c_python = results.best_of(lambda: reference.rollout(arm, x1, problem.n_steps, problem.dt, problem.integrator), 3)
  m, d = arm.mj_model, mujoco.MjData(arm.mj_model)

  def bare():
    for _ in range(evals):
      mujoco.mj_step(m, d)

  c_bare = results.best_of(bare, 5)
  rows, generations = [], {}
  variants = (
    ("chain", args.batches, "chain", "xla"),
    ("chain, Pallas kernel", args.batches if args.pallas else "", "chain", "pallas"),
    ("mjx", args.mjx_batches, "mjx", "xla"),
  )
  for name, batches, dynamics, kernel in variants:
    if not batches:
      continue
    problem = objective.Problem(pitchjax.load_model(dynamics=dynamics), kernel=kernel)
    for b in map(int, batches.split(",")):
      x = timings.random_valid(b, b)
      t0 = time.perf_counter()
      jax.block_until_ready(problem.eval(x))
      compile_s = time.perf_counter() - t0
      x2 = timings.random_valid(b + 1, b)
      run_s = results.best_of(lambda x2=x2, p=problem: jax.block_until_ready(p.eval(x2)), 3)
      rows.append((name, b, compile_s, run_s))
      print(rows[-1], flush=True)
    generations[name] = _generation_time(problem, args.swarm)
    if dynamics == "chain":
      generations[f"{name}, the loop on the device"] = _device_generation_time(problem, args.swarm)

  lines = [
    "# Throughput (benchmarks/throughput.py)",
    "",
    results.header(),
    f"Rollout: {problem.integrator}, {n_steps} steps of {problem.dt * 1e3:.2f} ms ({evals} dynamics evaluations), "
    f"float32 on the device, float64 in C.",
    f"Baselines (one core): C + Python torques {1 / c_python:.1f} rollouts/s; "
    f"bare mj_step x {evals}: {1 / c_bare:.0f} rollouts/s ({evals / c_bare:.0f} steps/s).",
    "",
    "| rollout | batch | compile (s) | run (ms) | rollouts/s | steps/s | vs C + Python | vs bare mj_step | "
    "vs bare mj_step per core |",
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  for name, b, compile_s, run_s in rows:
    rate = b / run_s
    lines.append(
      f"| {name} | {b} | {compile_s:.1f} | {run_s * 1e3:.2f} | {rate:.0f} | {rate * n_steps:.0f} | "
      f"{rate * c_python:.1f}x | {rate * c_bare:.2f}x | {rate * c_bare / devices.available_cores():.2f}x |"
    )
  lines += [""] + [
    f"One PSO generation of a swarm of {args.swarm} (ask, rollouts, tell), {name}: {g * 1e3:.2f} ms."
    for name, g in generations.items()
  ]
  lines += [
    f"(The loop on the device: `Config.search_loop='device'`, {swarm.DEVICE_CHUNK} generations a call inside "
    "`lax.while_loop`, the time of a call over them.)"
  ]
  if args.no_extras:
    results.write_table(args.out, lines)
    return
  (n, with_switches), (n_plain, without) = _switch_steps_cost(arm, args.switch_batch)
  lines += [
    "",
    f"The steps from every switch (chain, batch {args.switch_batch}, best of 5 each, interleaved): the default's "
    f"{n} steps take {with_switches * 1e3:.2f} ms, the same program with {n_plain} ({n_plain - arm.n_timings} "
    f"regular) {without * 1e3:.2f} ms: {with_switches / without:.3f}x, for {n / n_plain:.3f}x the steps.",
    "",
    _stages_cost(arm, args.switch_batch),
    "",
    *constraints,
  ]
  results.write_table(args.out, lines)


if __name__ == "__main__":
  main()
