"""The ``pitchjax`` command line, thin over the library.

    pitchjax simulate [--timings paper | FILE.json] [--json OUT.json]
    pitchjax optimize [--method M] [--seed N] [--preset matlab|default] [--out DIR] ...

Bad input (options, files, timings) is one line on stderr and exit code 2.
"""

import argparse
import os
import sys

import numpy as np

from pitchjax import model as model_lib
from pitchjax import objective, paper, results, sim, solve
from pitchjax import timings as timings_lib
from pitchjax.optim import gradient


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
    help='"paper" for Table IV, or a JSON file: {"t_on": [...7], "t_off": [...7]} (s) or a saved result',
  )
  s.add_argument("--json", metavar="OUT.json", help="also write the results to this file")
  s.add_argument("--duration", type=float, default=paper.DURATION, help="simulated time (s)")
  s.add_argument("--dt", type=float, default=sim.DEFAULT_DT, help="integration step (s)")
  s.add_argument("--integrator", choices=sim.INTEGRATORS, default=sim.DEFAULT_INTEGRATOR)
  o = sub.add_parser("optimize", help="optimize the 14 MTG timings for the ball's velocity toward the batter")
  o.add_argument("--method", choices=solve.METHODS, default=None, help="default: the preset's")
  o.add_argument("--preset", choices=solve.PRESETS, default="default", help="matlab: the paper's procedure")
  o.add_argument("--seed", type=int, default=0)
  o.add_argument("--swarm-size", type=int, default=None, help="particles (default: the preset's)")
  o.add_argument("--max-iterations", type=int, default=None, help="PSO iteration limit (default: the preset's)")
  o.add_argument("--restarts", type=int, default=None, help="independent swarms (default: the preset's)")
  o.add_argument("--optimizer", choices=gradient.OPTIMIZERS, default=None, help="gradient methods' optimizer")
  o.add_argument("--starts", type=int, default=None, help="random starts of --method gradient")
  o.add_argument("--gradient-iterations", type=int, default=None, help="steps of the gradient methods")
  o.add_argument("--out", metavar="DIR", default=None, help="write DIR/result.json and DIR/trajectory.npz")
  return parser


def _print_report(report: dict, source: str):
  v, speed = report["ball_velocity"], report["ball_speed"]
  print(f"Ball velocity at release (t = {report['duration']:.3f} s), timings: {source}")
  print(f"  {'':8}{'x':>9}{'y':>9}{'z':>9}{'speed':>9}")
  print(f"  {'m/s':8}" + "".join(f"{c:9.2f}" for c in (*v, speed)))
  print(f"  {'mph':8}" + "".join(f"{c / results.MPH:9.2f}" for c in (*v, speed)))
  print(f"  {'paper':8}" + "".join(f"{c:9.2f}" for c in (*paper.BALL_VELOCITY, paper.BALL_SPEED)) + "  m/s (sec. IV)")
  print()
  print("Joint angles at release (deg; + is MAR, H.FLX, ER, E.FLX, W.EXT)")
  print(f"  {'joint':22}{'this model':>12}{'paper sim':>12}{'literature':>12}   (Table V)")
  for name, sim_deg, lit_deg in zip(
    model_lib.JOINTS, paper.TABLE_V_SIMULATION_DEG, paper.TABLE_V_LITERATURE_DEG, strict=True
  ):
    print(f"  {name:22}{report['release_angles_deg'][name]:12.1f}{sim_deg:12.1f}{lit_deg:12.1f}")


def _simulate(args):
  if args.timings == "paper":
    timings = timings_lib.paper_timings()
  else:
    timings = timings_lib.load(args.timings)
  if args.json is not None and not os.path.isdir(os.path.dirname(os.path.abspath(args.json))):
    raise ValueError(f"no folder for --json {args.json}")
  model = model_lib.load_model()
  traj = sim.simulate(model, timings, duration=args.duration, dt=args.dt, integrator=args.integrator)
  report = results.release_report(traj, timings)
  _print_report(report, args.timings)
  if args.json is not None:
    results.write_json(args.json, report)


class _ProgressBar:
  """One line on stderr, rewritten in place on a terminal, every 25 iterations otherwise."""

  def __init__(self, cost_kind):
    self.cost_kind, self.stage = cost_kind, None
    self.tty = sys.stderr.isatty()

  def __call__(self, stage, iteration, best, rollouts, elapsed):
    if stage != self.stage and self.stage is not None and self.tty:
      sys.stderr.write("\n")
    self.stage = stage
    vx = float(objective.forward_velocity(best, self.cost_kind))
    speed = "infeasible" if np.isnan(vx) else f"best v_x {vx:7.3f} m/s"
    line = f"[{stage}] iteration {iteration:5d}  {speed}  {rollouts:8d} rollouts  {rollouts / elapsed:6.0f} rollouts/s"
    if self.tty:
      sys.stderr.write("\r" + line)
    elif iteration % 25 == 0:
      sys.stderr.write(line + "\n")
    sys.stderr.flush()

  def close(self):
    if self.tty and self.stage is not None:
      sys.stderr.write("\n")


def _print_timings(t: timings_lib.Timings):
  print("Optimized timings (ms), laid out as the paper's Table IV")
  print(f"  {'':10}" + "".join(f"{name:>8}" for name in model_lib.MTGS))
  for label, ours, theirs in (
    ("t_on", t.t_on, paper.TABLE_IV_T_ON_MS),
    ("t_off", t.t_off, paper.TABLE_IV_T_OFF_MS),
  ):
    print(f"  {label:10}" + "".join(f"{1e3 * v:8.1f}" for v in ours))
    print(f"  {'  paper':10}" + "".join(f"{v:8.1f}" for v in theirs))
  print(f"  {'on for':10}" + "".join(f"{1e3 * (b - a):8.1f}" for a, b in zip(t.t_on, t.t_off, strict=True)))


def _optimize(args):
  overrides = {
    k: v
    for k, v in {
      "method": args.method,
      "seed": args.seed,
      "swarm_size": args.swarm_size,
      "max_iterations": args.max_iterations,
      "restarts": args.restarts,
      "optimizer": args.optimizer,
      "starts": args.starts,
      "gradient_iterations": args.gradient_iterations,
    }.items()
    if v is not None
  }
  config = solve.preset(args.preset, **overrides)  # validates before anything compiles
  if args.out is not None:
    os.makedirs(args.out, exist_ok=True)
  model = model_lib.load_model()
  bar = _ProgressBar(config.cost)
  try:
    result = solve.optimize(model, config, progress=bar)
  finally:
    bar.close()
  traj = sim.simulate(
    model, result.timings, duration=config.duration, dt=config.dt, integrator=config.integrator, validate=False
  )
  doc = results.result_document(result, traj)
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
  _print_timings(result.timings)
  print()
  _print_report(doc, f"optimized ({config.method}, seed {config.seed})")
  if args.out is not None:
    results.write_json(os.path.join(args.out, "result.json"), doc)
    results.write_atomic(os.path.join(args.out, "trajectory.npz"), results.trajectory_npz(traj))
    print(f"\nwrote {os.path.join(args.out, 'result.json')} and trajectory.npz")


def main(argv=None) -> int:
  """Runs the command line; returns the exit code (2 for bad input)."""
  try:
    args = _parser().parse_args(argv)
    {"simulate": _simulate, "optimize": _optimize}[args.command](args)
  except (_UsageError, ValueError) as e:
    print(f"pitchjax: error: {e}", file=sys.stderr)
    return 2
  return 0


if __name__ == "__main__":
  sys.exit(main())
