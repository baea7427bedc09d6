"""The upper body's fastest pitch against the duration from front-foot contact to release (issue 33, item 3).

The duration is a setting, swept as the paper swept its own (docs/upper-body.md 5.2): for each of ``--durations``,
pattern search (MATLAB's rules, the paper's cost) from the best ``--polish`` of every known optimum (``--start-from``:
every point of the files given, ``front_check.start_points``), each stretched to the
duration (every switch time times T / the model's duration: the same motor program, faster or slower), at most
``--budget`` rollouts a duration.  A row per duration is appended to ``DIR/durations.jsonl`` as it ends, so a run
stopped goes on from there; ``--check`` steps each optimum again by MuJoCo C at 1e-5 s over its duration
(``reference.fine_check``).

    python benchmarks/duration_sweep.py --start-from FILE... --out DIR [--durations 0.12,0.145,0.17,0.2]
    python benchmarks/duration_sweep.py --check --out DIR

Writes ``DIR/table.md`` (v_x, the elbow's varus, dv/dT between neighbours) and ``DIR/figure.png``.
"""

import argparse
import json
import pathlib

import numpy as np

import pitchjax
from pitchjax import loads, objective, reference, results, solve, timings

_VARUS = loads.NAMES.index("elbow_varus")


def _rows(path: pathlib.Path) -> list[dict]:
  return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _search(model, duration, starts, args) -> dict:
  """The best pitch of ``duration`` (s), pattern search from ``starts`` (K, 2 nm) stretched to it."""
  stretched = np.clip(starts * duration / model.definition.duration, 0.0, duration)
  config = solve.preset(
    "default",
    method="patternsearch",
    polish=args.polish,
    start_points=tuple(map(tuple, stretched.tolist())),
    budget=args.budget,
    duration=duration,
  )
  r = solve.optimize(model, config)
  return {
    "duration": duration,
    "vx": float(r.evaluation.ball_velocity[0]),
    "feasible": bool(objective.feasible_within_tolerance(r.evaluation)),
    "varus": float(np.max(r.trajectory.load_peak[:, _VARUS])),
    "rollouts": r.n_rollouts,
    "wall_time": r.wall_time,
    "search": f"pattern search (MATLAB's rules, the paper's cost) from the best {args.polish} of {len(starts)} known "
    f"optima stretched to the duration, at most {args.budget} rollouts",
    "device": results.environment()["device"]["kind"],
    "timings": np.asarray(timings.as_array(r.timings), dtype=float).tolist(),
  }


def _check(model, row) -> dict:
  check = reference.fine_check(model, np.asarray(row["timings"]), row["duration"])
  return {
    "c_vx": float(check.ball_vel[0]),
    "c_varus": float(check.load_peak[_VARUS]),
    "c_torque_excess": float(check.torque.max()),
    "c_rom_excess": float(check.rom.max()),
  }


def _table(rows, checks) -> list[str]:
  lines = [
    "# The upper body's fastest pitch against the duration (benchmarks/duration_sweep.py)",
    "",
    f"Each duration: {'; '.join(sorted({r['search'] for r in rows}))}. Searched on: "
    f"{', '.join(sorted({r['device'] for r in rows}))}. dv/dT: to the next duration. C: MuJoCo C at 1e-5 s over the "
    "duration (v_x, varus, torque and ROM excesses), where checked.",
    "",
    "| duration (s) | v_x (m/s) | feasible | peak varus (N m) | dv/dT (m/s per 10 ms) | rollouts | wall (s) | C |",
    "| --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  for i, r in enumerate(rows):
    slope = (
      ""
      if i + 1 == len(rows)
      else f"{(rows[i + 1]['vx'] - r['vx']) / (rows[i + 1]['duration'] - r['duration']) / 100:.2f}"
    )
    c = checks.get(r["duration"])
    where = (
      ""
      if c is None
      else f"{c['c_vx']:.3f}, {c['c_varus']:.1f}, {c['c_torque_excess']:.2f} N m, {c['c_rom_excess']:.3f} deg"
    )
    lines.append(
      f"| {r['duration']:g} | {r['vx']:.3f} | {'yes' if r['feasible'] else 'NO'} | {r['varus']:.1f} | {slope} | "
      f"{r['rollouts']} | {r['wall_time']:.0f} | {where} |"
    )
  return lines


def _figure(rows, path):
  import matplotlib

  matplotlib.use("Agg")
  from matplotlib import pyplot as plt

  t = [1e3 * r["duration"] for r in rows]
  fig, axes = plt.subplots(1, 2, figsize=(9, 3.5), constrained_layout=True)
  axes[0].plot(t, [r["vx"] for r in rows], "o-")
  axes[0].set_ylabel("best v_x found (m/s)")
  axes[1].plot(t, [r["varus"] for r in rows], "s-")
  axes[1].set_ylabel("its peak |elbow varus| (N m)")
  for ax in axes:
    ax.set_xlabel("duration, front-foot contact to release (ms)")
    ax.grid(alpha=0.3)
  fig.savefig(path, dpi=120)
  plt.close(fig)


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--out", required=True, help="the folder of durations.jsonl, table.md and figure.png")
  parser.add_argument("--check", action="store_true", help="step each duration's optimum in MuJoCo C")
  parser.add_argument("--model", default="upper-body")
  parser.add_argument("--durations", default="0.12,0.145,0.17,0.2", help="seconds, comma-separated")
  parser.add_argument(
    "--start-from",
    nargs="+",
    default=None,
    metavar="FILE",
    help="files of points (front_check.known_points reads them)",
  )
  parser.add_argument("--polish", type=int, default=2, help="pattern search from the best N stretched optima")
  parser.add_argument("--budget", type=int, default=10000, help="the most rollouts a duration")
  args = parser.parse_args()
  out = pathlib.Path(args.out)
  log = out / "durations.jsonl"
  try:
    durations = [float(v) for v in args.durations.split(",")]
  except ValueError:
    parser.error("--durations takes comma-separated numbers (s)")
  if not all(d > 0 for d in durations):
    parser.error("--durations must be positive")
  model = pitchjax.load_model(args.model)  # after the options are checked: a bad one fails at once
  checks = {}
  if args.check:
    checks = {r["duration"]: _check(model, r) for r in _rows(log)}
  else:
    if not args.start_from:
      parser.error("--start-from FILE... is needed to search (or --check a run's rows)")
    import front_check  # beside this script, on the path when it runs as one

    try:
      starts = front_check.start_points(args.start_from, model.n_timings)
    except ValueError as e:
      parser.error(f"--start-from: {e}")
    out.mkdir(parents=True, exist_ok=True)
    done = {r["duration"] for r in _rows(log)}
    for duration in durations:
      if duration in done:
        continue
      row = _search(model, duration, starts, args)
      print(
        f"{duration:g} s: v_x {row['vx']:.3f} m/s, varus {row['varus']:.1f} N m, {row['rollouts']} rollouts, "
        f"{row['wall_time']:.0f} s",
        flush=True,
      )
      with log.open("a") as f:
        f.write(json.dumps(row) + "\n")
  rows = sorted(_rows(log), key=lambda r: r["duration"])
  if not rows:
    parser.error(f"no rows in {log}")
  results.write_atomic(out / "table.md", "\n".join(_table(rows, checks)) + "\n")
  _figure(rows, out / "figure.png")
  print((out / "table.md").read_text())


if __name__ == "__main__":
  main()
