"""The ``pitchjax`` command line, thin over the library.

    pitchjax simulate [--timings paper | FILE.json] [--json OUT.json]

Bad input (options, files, timings) is one line on stderr and exit code 2.
"""

import argparse
import json
import os
import sys
import tempfile

import numpy as np

from pitchjax import model as model_lib
from pitchjax import paper, sim
from pitchjax import timings as timings_lib

_MPH = 0.44704  # m/s per mile per hour, exact (1609.344 m / 3600 s)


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
  return parser


def release_report(traj: sim.Trajectory, timings: timings_lib.Timings) -> dict:
  """The numbers ``pitchjax simulate`` prints and writes, for one unbatched trajectory."""
  v = np.asarray(traj.ball_vel[-1], dtype=float)
  speed = float(np.linalg.norm(v))
  angles = np.rad2deg(np.asarray(traj.q[-1], dtype=float))
  return {
    "ball_velocity": v.tolist(),
    "ball_speed": speed,
    "ball_speed_mph": speed / _MPH,
    "release_angles_deg": dict(zip(model_lib.JOINTS, angles.tolist(), strict=True)),
    "duration": float(traj.time[-1]),
    "timings": timings.to_dict(),
  }


def _print_report(report: dict, source: str):
  v, speed = report["ball_velocity"], report["ball_speed"]
  print(f"Ball velocity at release (t = {report['duration']:.3f} s), timings: {source}")
  print(f"  {'':8}{'x':>9}{'y':>9}{'z':>9}{'speed':>9}")
  print(f"  {'m/s':8}" + "".join(f"{c:9.2f}" for c in (*v, speed)))
  print(f"  {'mph':8}" + "".join(f"{c / _MPH:9.2f}" for c in (*v, speed)))
  print(f"  {'paper':8}" + "".join(f"{c:9.2f}" for c in (*paper.BALL_VELOCITY, paper.BALL_SPEED)) + "  m/s (sec. IV)")
  print()
  print("Joint angles at release (deg; + is MAR, H.FLX, ER, E.FLX, W.EXT)")
  print(f"  {'joint':22}{'this model':>12}{'paper sim':>12}{'literature':>12}   (Table V)")
  for name, sim_deg, lit_deg in zip(
    model_lib.JOINTS, paper.TABLE_V_SIMULATION_DEG, paper.TABLE_V_LITERATURE_DEG, strict=True
  ):
    print(f"  {name:22}{report['release_angles_deg'][name]:12.1f}{sim_deg:12.1f}{lit_deg:12.1f}")


def _write_json(path, doc):
  """Writes JSON atomically: a temporary file in the same folder, then a rename."""
  folder = os.path.dirname(os.path.abspath(path))
  fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".json")
  try:
    with os.fdopen(fd, "w") as f:
      json.dump(doc, f, indent=2)
      f.write("\n")
    os.replace(tmp, path)
  except BaseException:
    os.unlink(tmp)
    raise


def _simulate(args):
  if args.timings == "paper":
    timings = timings_lib.paper_timings()
  else:
    timings = timings_lib.load(args.timings)
  if args.json is not None and not os.path.isdir(os.path.dirname(os.path.abspath(args.json))):
    raise ValueError(f"no folder for --json {args.json}")
  model = model_lib.load_model()
  traj = sim.simulate(model, timings, duration=args.duration, dt=args.dt, integrator=args.integrator)
  report = release_report(traj, timings)
  _print_report(report, args.timings)
  if args.json is not None:
    _write_json(args.json, report)


def main(argv=None) -> int:
  """Runs the command line; returns the exit code (2 for bad input)."""
  try:
    args = _parser().parse_args(argv)
    {"simulate": _simulate}[args.command](args)
  except (_UsageError, ValueError) as e:
    print(f"pitchjax: error: {e}", file=sys.stderr)
    return 2
  return 0


if __name__ == "__main__":
  sys.exit(main())
