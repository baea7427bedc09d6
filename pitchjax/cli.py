"""The ``pitchjax`` command line, thin over the library.

    pitchjax simulate [--timings paper | FILE.json] [--json OUT.json] [--athlete FILE]
    pitchjax optimize [--method M] [--seed N] [--preset matlab|default|cmaes] [--out DIR] [--plots] ...
    pitchjax render RESULT.json [--out pitch.gif|pitch.png] [--camera side|behind] [--backend B] [--flight-frames N]
    pitchjax loads RESULT.json
    pitchjax tradeoff [--component elbow_varus] [--limits 40,60,...] [--seed N] [--preset P] [--out DIR]
    pitchjax sweep SPEC.toml --out DIR [--coordinator HOST:PORT --num-processes N --process-id I]

Every command but sweep takes ``--athlete FILE`` (a TOML or JSON athlete, ``pitchjax.athlete``);
render and loads use a saved result's athlete unless given one.
Bad input (options, files, timings) is one line on stderr and exit code 2.
Compiled programs are kept between runs in JAX's persistent compilation cache,
``$XDG_CACHE_HOME/pitchjax/jax`` (``~/.cache/pitchjax/jax``), unless a cache is
already chosen (``JAX_COMPILATION_CACHE_DIR``).
"""

import argparse
import contextlib
import fcntl
import functools
import json
import os
import shutil
import signal
import sys
import tempfile
import time

import jax
import numpy as np

from pitchjax import flight, loads, objective, render, results, search, sensitivity, sim, solve, studies, sweeps
from pitchjax import model as model_lib
from pitchjax import timings as timings_lib
from pitchjax.search import cmaes


class _UsageError(Exception):
  pass


class _Parser(argparse.ArgumentParser):
  """argparse, with a usage error raised as one line instead of printed with the usage."""

  def error(self, message):
    raise _UsageError(message)


def _parser():
  parser = _Parser(prog="pitchjax", description="Predictive simulation of the baseball pitch.")
  sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
  s = sub.add_parser("simulate", help="simulate the arm acceleration phase for one timing vector")
  s.add_argument(
    "--timings",
    default="paper",
    help='"paper" for Table IV (the paper\'s model), or a JSON file: {"t_on": [...], "t_off": [...]} (s, one pair '
    "per MTG) or a saved result",
  )
  s.add_argument("--json", metavar="OUT.json", help="also write the results to this file")
  s.add_argument("--duration", type=float, default=None, help="simulated time (s; default: the model's)")
  s.add_argument("--dt", type=float, default=sim.DEFAULT_DT, help="integration step (s)")
  s.add_argument("--integrator", choices=sim.INTEGRATORS, default=sim.DEFAULT_INTEGRATOR)
  o = sub.add_parser(
    "optimize", help="optimize the MTG timings (14 for the paper's arm) for the ball's velocity toward the batter"
  )
  o.add_argument("--seed", type=int, default=None, help="PRNG seed (default 0)")
  o.add_argument("--swarm-size", type=int, default=None, help="particles (default: the preset's)")
  o.add_argument("--max-iterations", type=int, default=None, help="PSO iteration limit (default: the preset's)")
  o.add_argument("--restarts", type=int, default=None, help="independent swarms (default: the preset's)")
  o.add_argument(
    "--function-tolerance",
    type=float,
    default=None,
    help="PSO stall test: stop a swarm once its best moved by at most this (relative) in 20 iterations",
  )
  o.add_argument(
    "--parallel-swarms",
    type=int,
    default=None,
    help="restarts run side by side, one batch a generation (default: all on a GPU, one on a CPU)",
  )
  o.add_argument(
    "--initial-sample",
    type=int,
    default=None,
    help="start each swarm, or a first gradient stage, from the best of this many random timings (0: uniform, MATLAB's;"
    " default: the preset's)",
  )
  o.add_argument("--starts", type=int, default=None, help="the gradient stage's starts (and the sample stage's best)")
  o.add_argument("--gradient-iterations", type=int, default=None, help="the gradient stage's steps")
  o.add_argument(
    "--width", type=float, default=None, help="the gradient stage's activation edge (s): 0, the exact law (default)"
  )
  o.add_argument(
    "--penalty",
    type=float,
    default=None,
    help="the swarms' cost: -v_x plus this many m/s per deg, N m or ms of violation (default: the preset's)",
  )
  o.add_argument(
    "--budget",
    type=int,
    default=None,
    help="the most rollout-equivalents of the whole run, a linearization at its price (default: the preset's)",
  )
  o.add_argument(
    "--search-loop",
    choices=solve.SEARCH_LOOPS,
    default=None,
    help="host: a generation a round trip; device: the swarms' generations inside lax.while_loop (default: host)",
  )
  o.add_argument(
    "--kernel",
    choices=objective.KERNELS,
    default=None,
    help="xla: the search's rollouts as XLA compiles them; pallas: one Pallas kernel (a GPU's; default: xla)",
  )
  o.add_argument(
    "--held-off",
    default=None,
    metavar="MTGS",
    help="MTGs the CMA-ES runs hold off, comma-separated (e.g. IR; --preset cmaes; the polish searches every timing)",
  )
  o.add_argument(
    "--off-window",
    type=float,
    default=None,
    metavar="FRACTION",
    help="the CMA-ES runs read a window shorter than this fraction of the duration as off (--preset cmaes; default 0)",
  )
  for flag, name in _LOAD_FLAGS.items():
    unit = loads.COMPONENTS[name].unit
    o.add_argument(flag, type=float, default=None, metavar=unit.replace(" ", "_"), help=f"limit |{name}| ({unit})")
  o.add_argument(
    "--objective",
    choices=objective.OBJECTIVES,
    default=None,
    help="vx: the fastest ball toward the batter (the paper's); strike: the fastest that crosses the zone",
  )
  o.add_argument(
    "--target",
    default=None,
    metavar="SPOT",
    help="with --objective strike: middle, low, high, low-away (a right-handed batter's) or X,Z (m, catcher's view)",
  )
  o.add_argument("--target-tolerance", type=float, default=None, metavar="M", help="how near the target (m; 0.05)")
  o.add_argument(
    "--out",
    metavar="DIR",
    default=None,
    help="write DIR/result.json and DIR/trajectory.npz, and DIR/checkpoint.json as the run goes",
  )
  o.add_argument("--resume", metavar="DIR", default=None, help="continue the interrupted run of --out DIR")
  o.add_argument("--plots", action="store_true", help="also write the figures (PNG) to DIR (needs --out)")
  r = sub.add_parser("render", help="render a saved result (or timings) as a GIF, or its last frame as a PNG")
  r.add_argument("result", metavar="RESULT.json", help="a result.json of optimize, or timings as for simulate")
  r.add_argument("--out", default="pitch.gif", help="a .gif (the animation) or .png (the last frame)")
  r.add_argument("--camera", choices=render.CAMERAS, default="side")
  r.add_argument("--backend", choices=render.BACKENDS, default=None, help="default: EGL, then OSMesa, then matplotlib")
  r.add_argument("--frames", type=int, default=31)
  r.add_argument(
    "--flight-frames", type=int, default=12, help="frames of the ball's flight to the plate after release (0: none)"
  )
  r.add_argument("--fps", type=float, default=15.0)
  ld = sub.add_parser("loads", help="the joint loads of a saved result (or timings), beside published values")
  ld.add_argument("result", metavar="RESULT.json", help="a result.json of optimize, or timings as for simulate")
  t = sub.add_parser("tradeoff", help="the best v_x under each of a set of limits on one joint-load component")
  t.add_argument("--component", choices=loads.NAMES, default="elbow_varus")
  t.add_argument(
    "--budget",
    type=int,
    default=None,
    help="the most rollout-equivalents of each search, its warm starts included (default: none)",
  )
  for p in (o, t):
    p.add_argument(
      "--method",
      default=None,
      help=f"the stages, joined by '+': {', '.join(solve.METHODS)}, ... (default: the preset's)",
    )
    p.add_argument(
      "--polish",
      type=int,
      default=None,
      help="pattern search from the best N ends of the stage before it (default: the preset's)",
    )
    p.add_argument(
      "--start-from",
      nargs="+",
      default=None,
      metavar="FILE",
      help="timing or result files the first stage starts from (--method patternsearch or gradient; with --polish N "
      "pattern search polishes the best N of them)",
    )
    p.add_argument(
      "--preset",
      choices=solve.PRESETS,
      default="default",
      help="matlab: the paper's procedure; cmaes: many small CMA-ES runs for the swarms (docs/optimizers.md)",
    )
    p.add_argument(
      "--release",
      action="append",
      default=None,
      metavar="ANGLE=LO:HI",
      help="hold ANGLE at release in [LO, HI] deg, repeatable: a joint's (the model's coordinates, as its ROM) or the "
      f"upper body's {' or '.join(model_lib.TRUNK_TILTS)} from the vertical (+ toward the plate, the glove side)",
    )
  t.add_argument("--limits", default=None, help="comma-separated limits (N or N m); default: --levels from --lowest")
  t.add_argument("--lowest", type=float, default=studies.DEFAULT_LOWEST, help="the tightest default limit")
  t.add_argument("--levels", type=int, default=studies.DEFAULT_LEVELS, help="default limits below the free peak")
  t.add_argument("--seed", type=int, default=0, help="the first search's PRNG seed")
  t.add_argument("--seeds", type=int, default=1, help="searches per limit (seeds --seed, --seed + 1, ...); the best")
  t.add_argument(
    "--out",
    metavar="DIR",
    default=None,
    help="write DIR/front.md, front.json and front.png, and DIR/searches/ as it goes (run again to go on)",
  )
  w = sub.add_parser("sweep", help="one optimization per variant of a study spec (pitchjax.sweeps), resumable")
  w.add_argument("spec", metavar="SPEC", help="a TOML or JSON sweep spec (docs/athletes.md, Sweeps)")
  w.add_argument("--out", metavar="DIR", required=True, help="DIR/sweep.csv and DIR/variants/NAME/result.json")
  w.add_argument("--coordinator", metavar="HOST:PORT", default=None, help="JAX's multi-process coordinator")
  w.add_argument("--num-processes", type=int, default=None, help="with --coordinator: the processes in all")
  w.add_argument("--process-id", type=int, default=None, help="with --coordinator: this process's index")
  for p in (s, o, r, ld, t):
    p.add_argument(
      "--model",
      choices=tuple(model_lib.MODELS),
      default=None,
      help="paper: the paper's arm (default); upper-body: pelvis, trunk and arm from foot contact (docs/upper-body.md)",
    )
    p.add_argument(
      "--athlete",
      metavar="FILE",
      default=None,
      help="a TOML or JSON athlete (height, mass, segments; docs/athletes.md); default: the paper's average male",
    )
  return parser


def _model(args, saved=None):
  """The model ``--model`` names, else the one a saved result (or checkpoint) records, else the paper's; for
  ``--athlete``'s athlete, else the saved one's, else the reference's."""
  athlete, name = args.athlete, args.model
  if saved is not None:
    athlete = results.saved_athlete(saved) if athlete is None else athlete
    recorded = results.saved_model(saved)
    if name is not None and recorded is not None and name != recorded:
      raise ValueError(f"{saved} is of the {recorded} model, not {name}")
    name = name or recorded
  model = model_lib.load_model(name or model_lib.PAPER.name, athlete=athlete)
  if model.definition is not model_lib.PAPER:
    print(f"model: {model.definition.name}")
  if not model.athlete.is_reference:
    print(f"athlete: {model.athlete.label}")
  return model


# The load limits the command line takes (Python's Config.load_limits takes any component).
_LOAD_FLAGS = {"--max-elbow-varus": "elbow_varus", "--max-shoulder-force": "shoulder_proximal_force"}


def _check_file_folder(path, option):
  """That ``path``'s folder exists and takes a new file: before any work, one line if not."""
  folder = os.path.dirname(os.path.abspath(path))
  if not os.path.isdir(folder):
    raise ValueError(f"no folder for {option} {path}")
  results.check_writable(folder, f"{option} {os.path.basename(path)}")


def _simulate(args):
  if args.timings == "paper":
    if args.model not in (None, model_lib.PAPER.name):
      raise ValueError(f"Table IV's timings are the paper's model's: give --timings FILE for the {args.model} model")
    timings = timings_lib.paper_timings()
  else:
    timings = timings_lib.load(args.timings)
  if args.json is not None:
    _check_file_folder(args.json, "--json")
  model = _model(args, None if args.timings == "paper" else args.timings)
  traj = sim.simulate(model, timings, duration=args.duration, dt=args.dt, integrator=args.integrator, loads=True)
  report = results.release_report(traj, timings, model) | {
    "joint_loads": results.load_report(traj),
    "flight": results.flight_report(model, traj),
    "athlete": model.athlete.to_dict(),
  }
  print(results.release_table(report, args.timings))
  print()
  print(results.loads_table(report["joint_loads"], args.timings))
  print()
  print(results.flight_table(report["flight"], args.timings))
  if args.json is not None:
    results.write_json(args.json, report)


class _StatusLine:
  """One line on stderr, rewritten in place on a terminal; elsewhere written out when it is due."""

  def __init__(self):
    self.key, self.tty = None, sys.stderr.isatty()

  def show(self, key, line, due):
    """Shows ``line``; on a terminal a new ``key`` (a stage) starts a new line."""
    if key != self.key and self.key is not None and self.tty:
      sys.stderr.write("\n")
    self.key = key
    if self.tty:
      sys.stderr.write("\r" + line)
    elif due:
      sys.stderr.write(line + "\n")
    sys.stderr.flush()

  def close(self):
    if self.tty and self.key is not None:
      sys.stderr.write("\n")


class _ProgressBar(_StatusLine):
  """A search's progress: every iteration on a terminal, every 25 otherwise."""

  def __init__(self, cost_kind):
    super().__init__()
    self.cost_kind = cost_kind

  def __call__(self, stage, iteration, best, rollouts, elapsed):
    vx = float(objective.forward_velocity(best, self.cost_kind))
    speed = "infeasible" if np.isnan(vx) else f"best v_x {vx:7.3f} m/s"
    line = f"[{stage}] iteration {iteration:5d}  {speed}  {rollouts:8d} rollouts  {rollouts / elapsed:6.0f} rollouts/s"
    self.show(stage, line, iteration % 25 == 0)


class _FrontProgress(_StatusLine):
  """A front's progress: its phase, searches done, rollouts; every batch on a terminal, every 50 otherwise."""

  def __init__(self):
    super().__init__()
    self.batches = 0

  def __call__(self, phase, done, total, rollouts, elapsed):
    self.batches += 1
    rate = f"{rollouts:9d} rollouts  {rollouts / elapsed:6.0f} rollouts/s"
    line = f"[front: {phase}] {done}/{total} searches done  {rate}"
    self.show(phase, line, self.batches % 50 == 0 or done == total)


def _optimize(args):
  overrides = {
    k: v
    for k, v in {
      "method": args.method,
      "seed": args.seed,
      "swarm_size": args.swarm_size,
      "max_iterations": args.max_iterations,
      "restarts": args.restarts,
      "function_tolerance": args.function_tolerance,
      "parallel_swarms": args.parallel_swarms,
      "initial_sample": args.initial_sample,
      "starts": args.starts,
      "width": args.width,
      "gradient_iterations": args.gradient_iterations,
      "penalty": args.penalty,
      "polish": args.polish,
      "budget": args.budget,
      "search_loop": args.search_loop,
      "kernel": args.kernel,
      "objective": args.objective,
      "target": args.target,
      "target_tolerance": args.target_tolerance,
      "held_off": None if args.held_off is None else tuple(n.strip() for n in args.held_off.split(",")),
      "off_window": args.off_window,
      "start_points": None if args.start_from is None else timings_lib.load_points(args.start_from),
    }.items()
    if v is not None
  }
  limits = {name: getattr(args, flag[2:].replace("-", "_")) for flag, name in _LOAD_FLAGS.items()}
  if limits := {name: v for name, v in limits.items() if v is not None}:
    overrides["load_limits"] = limits
  if args.release:
    overrides["release_limits"] = dict(map(_release_band, args.release))
  state = None
  if args.resume is not None:
    given = args.athlete is not None or args.model is not None
    if overrides or args.preset != "default" or args.out not in (None, args.resume) or given:
      raise ValueError("--resume DIR goes on with the run's own options: give it alone (with --plots if wanted)")
    args.out = args.resume
    state = _read_checkpoint(args.resume)
    config = solve.checkpoint_config(state)
  else:
    config = solve.preset(args.preset, **overrides)  # validates before anything compiles
  model = _model(args, None if args.resume is None else os.path.join(args.resume, _CHECKPOINT))
  # A band's angle and an MTG held off are the model's: checked before --out is made.
  objective.release_bounds(model.definition, config.release_limits)
  cmaes.held_off(model.definition, config.held_off)
  solve.check_start_points(model, config)
  if args.plots and args.out is None:
    raise ValueError("--plots writes next to result.json: give --out DIR")
  with contextlib.ExitStack() as stack:
    if args.out is not None:
      results.check_writable(args.out, "--out")
      stack.enter_context(_lock(args.out))
    signals = stack.enter_context(_interrupts())
    bar = _ProgressBar(config.cost)
    save = None if args.out is None else functools.partial(results.write_json, os.path.join(args.out, _CHECKPOINT))
    try:
      print(_plan(model, config))
      result = solve.optimize(
        model, None if state else config, progress=_checked(bar, signals), checkpoint=save, resume=state
      )
    except KeyboardInterrupt:
      raise _Interrupted(signals[-1], "interrupted before the first rollout ended; nothing was written") from None
    finally:
      bar.close()
    doc = results.result_document(result, model)
    _report(result, doc, model)
    written = _save(args.out, doc, result.trajectory) if args.out is not None else None
    if result.interrupted:
      if written is None:
        raise _Interrupted(signals[-1], "no --out given: nothing was written")
      resume = os.path.exists(os.path.join(args.out, _CHECKPOINT))
      then = (
        f"go on with: pitchjax optimize --resume {args.out}"
        if resume
        else "no unit of the search had ended: nothing to resume"
      )
      raise _Interrupted(signals[-1], f"wrote the best point so far to {written}; {then}")
    if args.out is not None:
      with contextlib.suppress(FileNotFoundError):  # none if the budget ended the run before a unit did
        os.remove(os.path.join(args.out, _CHECKPOINT))
    if args.plots:
      from pitchjax import plots  # matplotlib: imported by the commands that draw (docs/speed.md)

      sens = sensitivity.sensitivity(
        model, result.timings, duration=config.duration, dt=config.dt, integrator=config.integrator, validate=False
      )
      pitch = flight.pitch(model, result.trajectory)
      t_max = model_lib.joint_t_max(model.params)
      paths = plots.save_all(
        args.out,
        result.trajectory,
        result.timings,
        result.history,
        sens,
        config.cost,
        pitch,
        t_max=t_max,
        definition=model.definition,
      )
      print(f"wrote {', '.join(p.name for p in paths)}")


_CHECKPOINT = "checkpoint.json"


class _Interrupted(Exception):
  """A run stopped by a signal: the exit code is 128 + its number."""

  def __init__(self, signum, message):
    super().__init__(message)
    self.code = 128 + signum


@contextlib.contextmanager
def _interrupts():
  """SIGTERM raises KeyboardInterrupt, as SIGINT does; yields the signals received (SIGINT if none was seen).

  Python raises a handler's exception wherever the interpreter is, and drops one raised in a garbage collector's
  callback (JAX registers one): a run's progress callback goes through ``_checked``, which raises it again.
  """
  received = [signal.SIGINT]

  def handler(signum, frame):
    received.append(signum)
    raise KeyboardInterrupt

  previous = {n: signal.signal(n, handler) for n in (signal.SIGINT, signal.SIGTERM)}
  try:
    yield received
  finally:
    for n, h in previous.items():
      signal.signal(n, h)


def _checked(callback, received):
  """``callback``, raising KeyboardInterrupt first once a signal has been received (``received`` from
  ``_interrupts``): a signal whose exception Python dropped stops the run at its next iteration, not never."""

  def call(*args):
    if len(received) > 1:
      raise KeyboardInterrupt
    callback(*args)

  return call


@contextlib.contextmanager
def _lock(folder):
  """Holds ``folder/.lock`` for the run: a second run pointed at the same folder is refused."""
  with open(os.path.join(folder, ".lock"), "a+") as f:
    try:
      fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
      raise ValueError(f"{folder} is being written by another run") from None
    yield


def _read_checkpoint(folder):
  path = os.path.join(folder, _CHECKPOINT)
  try:
    with open(path) as f:
      return json.load(f)
  except FileNotFoundError:
    raise ValueError(f"no {_CHECKPOINT} in {folder}: nothing to resume (a finished run leaves none)") from None
  except (OSError, json.JSONDecodeError) as e:
    raise ValueError(f"cannot read {path}: {e}") from None


def _plan(model, config):
  """One line: the stages, the most rollouts they can take, and the time that means at the rate measured here."""
  problem = solve.objective_of(model, config)
  stages = solve.plan(config, problem.dim)
  most = sum(n for _, n in stages)
  capped = config.budget is not None and config.budget < most
  most = config.budget if capped else most
  batch = search.STAGES[config.stages[0]].batch(config, problem.dim)  # a program the run compiles anyway
  x = np.broadcast_to(0.5 * (problem.lower + problem.upper), (batch, problem.lower.size))
  jax.block_until_ready(problem.eval(x))  # compiles the program the search runs
  t0 = time.perf_counter()
  jax.block_until_ready(problem.eval(x))
  rate = batch / (time.perf_counter() - t0)
  parts = ", then ".join(f"{name} (at most {n})" for name, n in stages)
  limit = "the budget" if capped else "the stages' limits"
  bound = f"{most} rollouts ({limit})"
  return f"plan: {parts}: at most {bound}, {most / rate:.0f} s at the {rate:.0f} rollouts/s measured here"


def _report(result, doc, model):
  for stage in result.stages:
    print(
      f"{stage['method']}: {stage['iterations']} iterations, {stage['rollouts']} rollouts, "
      f"{stage['gradients']} gradients, "
      f"{stage['wall_time']:.1f} s, stopped on {stage['reason']} (exit flag {stage['exit_flag']})"
    )
  print(
    f"{result.n_rollouts} rollouts and {result.n_gradients} gradients in {result.wall_time:.1f} s "
    f"({result.n_rollouts / result.wall_time:.0f} rollouts/s); "
    f"{'feasible' if doc['feasible'] else 'INFEASIBLE'}; active constraints: "
    f"{', '.join(doc['constraints']['active']) or 'none'}"
  )
  print()
  print(results.table_iv(result.timings, model.definition))
  print()
  c = result.config
  source = f"optimized ({c.method}, seed {c.seed})"
  print(results.release_table(doc, source))
  print()
  print(results.loads_table(doc["joint_loads"], source))
  print()
  print(results.flight_table(doc["flight"], source))


def _save(folder, doc, traj):
  """Writes result.json and trajectory.npz to ``folder``; if that fails, to a fallback folder the error names."""
  try:
    return _write_result(folder, doc, traj)
  except OSError as e:
    fallback = tempfile.mkdtemp(prefix="pitchjax-result-")
    _write_result(fallback, doc, traj)
    raise ValueError(f"cannot write to {folder} ({e.strerror or e}); the result is in {fallback}") from None


def _write_result(folder, doc, traj):
  path = os.path.join(folder, "result.json")
  results.write_atomic(os.path.join(folder, "trajectory.npz"), results.trajectory_npz(traj))
  results.write_json(path, doc)
  print(f"\nwrote {path} and trajectory.npz")
  return path


def _render(args):
  render.output_format(args.out)  # a bad name fails before anything is simulated
  _check_file_folder(args.out, "--out")
  timings = timings_lib.load(args.result)
  sim_config = results.simulation_config(args.result)
  model = _model(args, args.result)
  if args.flight_frames < 0:
    raise ValueError(f"--flight-frames must be >= 0, got {args.flight_frames}")
  traj = sim.simulate(model, timings, validate=False, **sim_config)
  pitch = flight.pitch(model, traj) if args.flight_frames else None
  frames = render.render(
    model,
    traj,
    frames=args.frames,
    camera=args.camera,
    backend=args.backend,
    pitch=pitch,
    flight_frames=args.flight_frames,
  )
  render.save(frames, args.out, fps=args.fps)
  print(f"wrote {args.out}: {len(frames.images)} frames drawn by {frames.backend}")


def _loads(args):
  timings = timings_lib.load(args.result)
  traj = sim.simulate(
    _model(args, args.result), timings, validate=False, loads=True, **results.simulation_config(args.result)
  )
  print(results.loads_table(results.load_report(traj), args.result))


def _tradeoff(args):
  try:
    limits = None if args.limits is None else [float(v) for v in args.limits.split(",")]
  except ValueError:
    raise ValueError(f"--limits takes comma-separated numbers, got {args.limits!r}") from None
  overrides = {
    "method": args.method,
    "polish": args.polish,
    "start_points": None if args.start_from is None else timings_lib.load_points(args.start_from),
    "budget": args.budget,
    "release_limits": dict(map(_release_band, args.release or ())) or None,
  }
  config = solve.preset(args.preset, seed=args.seed, **{k: v for k, v in overrides.items() if v is not None})
  model = _model(args)
  objective.release_bounds(model.definition, config.release_limits)  # a band's angle is the model's
  solve.check_start_points(model, config)
  searches = None if args.out is None else os.path.join(args.out, _SEARCHES)
  if args.out is not None:
    results.check_writable(args.out, "--out")

  bar = _FrontProgress()
  with _interrupts() as signals:
    try:
      front = studies.tradeoff(
        model,
        args.component,
        limits,
        config,
        lowest=args.lowest,
        n_levels=args.levels,
        seeds=args.seeds,
        progress=_checked(bar, signals),
        checkpoints=searches,
      )
    except KeyboardInterrupt:
      then = "nothing was written (no --out)" if searches is None else f"the same command goes on from {searches}"
      raise _Interrupted(signals[-1], then) from None
    finally:
      bar.close()
  lines = studies.front_table(front)
  if front.failures:
    lines.append(
      "Search failures (the limits whose searches alone fell short of the front, lifted by a warm start from a "
      f"tighter limit's optimum): {front.failures}"
    )
  taken = [
    f"{'none' if np.isinf(p.limit) else f'{p.limit:g}'} <- {p.taken_from:g}"
    for p in front.points
    if p.taken_from is not None
  ]
  if taken:
    lines.append(
      "The budget spent before a warm start could lift them, these limits stand at a tighter limit's optimum "
      f"(limit <- the tighter one): {', '.join(taken)}"
    )
  print("\n".join(lines))
  lines += ["", *studies.front_story(front, functools.partial(results.active_constraints, model=model))]
  if args.out is not None:
    results.write_atomic(os.path.join(args.out, "front.md"), "\n".join(lines) + "\n")
    doc = {
      "component": front.component,
      "points": [
        {
          "limit": None if np.isinf(p.limit) else p.limit,
          "peak": p.peak,
          "searched": [None if np.isnan(v) else v for v in p.searched],
          "taken_from": p.taken_from,
          **results.result_document(p.result, model),
        }
        for p in front.points
      ],
      "failures": [None if np.isinf(v) else v for v in front.failures],
    }
    results.write_json(os.path.join(args.out, "front.json"), doc)
    from pitchjax import plots  # matplotlib: imported by the commands that draw (docs/speed.md)

    fig = plots.front(front)
    fig.savefig(os.path.join(args.out, "front.png"), dpi=120)
    shutil.rmtree(searches)  # the front written: nothing left to resume
    print(f"wrote front.md, front.json and front.png to {args.out}")


# Under a front's --out, the searches' checkpoints (studies.tradeoff's checkpoints).
_SEARCHES = "searches"


class _SweepProgress(_StatusLine):
  """A sweep's progress: variants done, and the running search's iteration."""

  def __init__(self):
    super().__init__()
    self.done, self.total = 0, None

  def variant(self, done, total, variant, row):
    self.done, self.total = done, total
    self.show("variant", f"[sweep] {done}/{total} variants done; {variant.name}: v_x {row['vx']:.3f} m/s", True)

  def search(self, stage, iteration, best, rollouts, elapsed):
    line = f"[sweep {self.done}/{self.total or '?'} done] [{stage}] iteration {iteration:5d}  {rollouts:8d} rollouts"
    self.show("search", line, False)


def _sweep(args):
  spec = sweeps.load_spec(args.spec)
  sweeps.variants(spec)  # checked before the runtime starts
  sweeps.initialize(args.coordinator, args.num_processes, args.process_id)
  bar = _SweepProgress()
  with _interrupts() as signals:
    try:
      rows = sweeps.run(
        spec, args.out, progress=_checked(bar.variant, signals), search_progress=_checked(bar.search, signals)
      )
    except KeyboardInterrupt:
      message = f"the variants done are in {args.out}; the same command goes on from them"
      raise _Interrupted(signals[-1], message) from None
    finally:
      bar.close()
  if jax.process_index() == 0:
    print(f"{len(rows)} variants; wrote {os.path.join(args.out, 'sweep.csv')}")


def _release_band(text: str) -> tuple[str, tuple[float, float]]:
  """``--release``'s ``ANGLE=LO:HI`` as ``(angle, (lo, hi))`` (deg)."""
  angle, _, band = text.partition("=")
  lo, _, hi = band.partition(":")
  try:
    return angle, (float(lo), float(hi))
  except ValueError:
    raise ValueError(f"--release takes ANGLE=LO:HI in deg (e.g. shoulder_abduction=-5:5), got {text!r}") from None


def _use_compilation_cache():
  """Points JAX's persistent compilation cache at pitchjax's, unless the user has chosen one, and keeps every
  program there, not only those that took JAX's default second to compile (unless the user has set that too).

  A second run then loads what the first compiled (docs/speed.md, "the compilation cache").
  Only the console script does this: ``main``, called from Python, leaves
  JAX's configuration alone.
  """
  if jax.config.jax_compilation_cache_dir is None:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    jax.config.update("jax_compilation_cache_dir", os.path.join(base, "pitchjax", "jax"))
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
      jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


def main(argv=None) -> int:
  """Runs the command line; returns the exit code (2 for bad input)."""
  try:
    args = _parser().parse_args(argv)
    commands = {
      "simulate": _simulate,
      "optimize": _optimize,
      "render": _render,
      "loads": _loads,
      "tradeoff": _tradeoff,
      "sweep": _sweep,
    }
    commands[args.command](args)
  except (_UsageError, ValueError) as e:
    print(f"pitchjax: error: {e}", file=sys.stderr)
    return 2
  except _Interrupted as e:
    print(f"pitchjax: interrupted: {e}", file=sys.stderr)
    return e.code
  return 0


def run():
  """The ``pitchjax`` console script: ``main`` with the persistent compilation cache on.

  A reader that closes its end of the output (``pitchjax simulate | head -1``) ends the command quietly, exit code 1,
  as Python's documentation of SIGPIPE recommends (https://docs.python.org/3/library/signal.html#note-on-sigpipe).
  """
  _use_compilation_cache()
  try:
    code = main()
    sys.stdout.flush()
  except BrokenPipeError:
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so that the flush at exit does not raise again
    code = 1
  sys.exit(code)


if __name__ == "__main__":
  run()
