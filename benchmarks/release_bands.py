"""The nearest optima with one angle at release held in bands, continued from a result (issue 34, local).

From a result's timings, whose angle at release is a: the levels above a are visited upward and those below it
downward, each by pattern search (MATLAB's rules, by the paper's cost) from the optimum of the level before it on
its side (the result itself for the first), under ``Config.release_limits`` = level +- the half width.  A path of
nearest optima, each a local search from its neighbour's: it answers what moving the angle costs near that
optimum, not what the best pitch at each level is (that needs a global search per level).  The angle is any of the
model's ``Definition.release_angles``: a joint's, or the upper body's trunk tilt against the vertical.  Each level's
optimum is stepped again by MuJoCo C at 1e-5 s (RK4, ``reference.fine_check``): its torque and ROM excesses, its
angle at release (a tilt read off C's state), its elbow varus.

Written under --out: ``levels.jsonl`` (a row per level, read back, so an interrupted run goes on where it stopped),
``table.md`` and ``figure.png`` (v_x and the elbow's varus moment against the level).

    python benchmarks/release_bands.py --result R.json --angle shoulder_abduction --levels -25,-15,-5,5,15
        [--half-width 2.5] --out DIR
"""

import argparse
import json
import pathlib
import time

import numpy as np

import pitchjax
from pitchjax import loads, objective, reference, results, sim, solve, timings

_VARUS = loads.NAMES.index("elbow_varus")


def _at_release(model, angle, q):
  """``angle``'s value (deg) at the angles ``q`` (rad) of release."""
  return float(sim.release_angles_deg(model, np.asarray(q))[model.definition.release_angles.index(angle)])


def _row(model, angle, result, level, half_width, start, wall):
  """A level's row: its search's optimum, read by the search and by MuJoCo C at 1e-5 s."""
  x = np.asarray(timings.as_array(result.timings), dtype=float)
  check = reference.fine_check(model, x)
  return {
    "held": angle,
    "level": level,
    "band": [level - half_width, level + half_width],
    "start": start,
    "vx": float(result.evaluation.ball_velocity[0]),
    "feasible": bool(objective.feasible_within_tolerance(result.evaluation)),
    "angle": _at_release(model, angle, result.trajectory.q[-1]),
    "varus": float(np.max(result.trajectory.load_peak[:, _VARUS])),
    "c_vx": float(check.ball_vel[0]),
    "c_angle": _at_release(model, angle, np.deg2rad(check.release_deg)),
    "c_varus": float(check.load_peak[_VARUS]),
    "c_torque_excess": float(check.torque.max()),
    "c_rom_excess": float(check.rom.max()),
    "rollouts": result.n_rollouts,
    "wall_time": wall,
    "timings": x.tolist(),
  }


def _order(levels, angle):
  """The levels as two paths out from ``angle``: upward from it, then downward; each (level, its predecessor or
  None for the start)."""
  up = sorted(v for v in levels if v >= angle)
  down = sorted((v for v in levels if v < angle), reverse=True)
  return [(v, path[i - 1] if i else None) for path in (up, down) for i, v in enumerate(path)]


def _table(rows, angle, free) -> list[str]:
  lines = [
    f"| {angle} at release (deg) | band | v_x (m/s) | feasible | elbow varus (N m) | C: angle, v_x, varus | "
    "C: torque, ROM excess | rollouts | wall (s) | from |",
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    f"| {free['angle']:.1f} (no band) | - | {free['vx']:.3f} | {free['feasible']} | {free['varus']:.1f} | "
    "- | - | - | - | the result |",
  ]
  for r in sorted(rows, key=lambda r: r["level"]):
    lo, hi = r["band"]
    lines.append(
      f"| {r['angle']:.2f} | {lo:g} to {hi:g} | {r['vx']:.3f} | {r['feasible']} | {r['varus']:.1f} | "
      f"{r['c_angle']:.2f}, {r['c_vx']:.3f}, {r['c_varus']:.1f} | {r['c_torque_excess']:.2f} N m, "
      f"{r['c_rom_excess']:.3f} deg | {r['rollouts']} | {r['wall_time']:.0f} | "
      f"{'the result' if r['start'] is None else r['start']} |"
    )
  return lines


def _figure(rows, angle, free, path):
  import matplotlib

  matplotlib.use("Agg")
  from matplotlib import pyplot as plt

  rows = sorted((r for r in rows if r["feasible"]), key=lambda r: r["level"])
  fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True)
  for ax, key, label in zip(axes, ("vx", "varus"), ("v_x at release (m/s)", "peak elbow varus (N m)"), strict=True):
    ax.plot([r["angle"] for r in rows], [r[key] for r in rows], "o-", label="nearest optimum in the band")
    ax.plot([free["angle"]], [free[key]], "k*", markersize=10, label="the result (no band)")
    ax.set_xlabel(f"{angle} at release (deg)")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
  axes[0].legend(fontsize=8)
  fig.savefig(path, dpi=120)
  plt.close(fig)


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--result", required=True, help="a result.json (the start, its model and athlete), or timings")
  parser.add_argument("--model", default=None, help="the model of bare timings (a result names its own)")
  parser.add_argument("--angle", required=True, help="the angle held at release: a joint's, or a trunk tilt")
  parser.add_argument(
    "--levels", required=True, help="comma-separated angles at release (deg; a joint's in the model's coordinates)"
  )
  parser.add_argument("--half-width", type=float, default=2.5, help="each band is level +- this (deg)")
  parser.add_argument("--out", required=True, help="the folder of levels.jsonl, table.md and figure.png")
  args = parser.parse_args()
  doc = json.loads(pathlib.Path(args.result).read_text())
  saved = results.saved_model(args.result)
  if saved is not None and args.model not in (None, saved):
    parser.error(f"--result is the {saved} model's; --model {args.model} disagrees")
  model = pitchjax.load_model(saved or args.model or "paper", athlete=results.saved_athlete(args.result))
  if args.angle not in model.definition.release_angles:
    parser.error(f"--angle must be one of {model.definition.release_angles}, got {args.angle!r}")
  try:
    levels = [float(v) for v in args.levels.split(",")]
  except ValueError:
    parser.error(f"--levels takes comma-separated numbers (deg), got {args.levels!r}")
  if not args.half_width > 0:
    parser.error(f"--half-width must be a positive number of deg, got {args.half_width}")
  out = pathlib.Path(args.out)
  out.mkdir(parents=True, exist_ok=True)
  log = out / "levels.jsonl"
  rows = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
  if other := {r.get("held", args.angle) for r in rows} - {args.angle}:
    parser.error(f"{log} holds {sorted(other)} at release, not {args.angle}: give another --out")
  x0 = np.asarray(timings.as_array(timings.load(args.result)), dtype=float)
  start = pitchjax.simulate(model, x0, validate=False, loads=True)
  free = {
    "angle": _at_release(model, args.angle, start.q[-1]),
    "vx": float(start.ball_vel[-1, 0]),
    "varus": float(np.max(start.load_peak[:, _VARUS])),
    "feasible": doc.get("feasible", "-"),  # bare timings do not say
  }
  for level, before in _order(levels, free["angle"]):
    if any(r["level"] == level for r in rows):
      continue
    x = x0 if before is None else np.asarray(next(r for r in rows if r["level"] == before)["timings"])
    band = {args.angle: (level - args.half_width, level + args.half_width)}
    config = solve.preset("default", method="patternsearch", release_limits=band)
    t0 = time.perf_counter()
    result = solve.SideBySide(model, [config]).polish({0: x}, "band")[0]
    rows.append(_row(model, args.angle, result, level, args.half_width, before, time.perf_counter() - t0))
    results.write_atomic(log, "".join(json.dumps(r) + "\n" for r in rows))
    print(json.dumps({k: v for k, v in rows[-1].items() if k != "timings"}), flush=True)
  lines = [
    f"# {args.angle} at release held in bands of +-{args.half_width:g} deg, continued from {args.result}",
    "",
    results.header(),
    "",
    *_table(rows, args.angle, free),
    "",
  ]
  results.write_atomic(out / "table.md", "\n".join(lines))
  _figure(rows, args.angle, free, out / "figure.png")
  print(f"wrote {out / 'table.md'}, {out / 'figure.png'}")


if __name__ == "__main__":
  main()
