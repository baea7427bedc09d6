"""What an angle held at release costs the elbow at a given ball speed: a speed-load front in each band (issue 34).

For each level of ``--angle`` (the shoulder's abduction, the arm slot, or a trunk tilt), the angle at release held
in level +- ``--half-width`` (``Config.release_limits``), and once with no band: the best v_x under each of
``--limits`` on the elbow's varus moment, every search of every front side by side (``studies.fronts``; on a GPU one
batch a poll for them all).  With ``--by`` (a second angle) and ``--by-levels``, a band for each pair of levels, both
angles held at once: a map.  The least varus that still throws at a speed v* is read off each front: the smallest
peak among its feasible optima at v* or faster (an upper bound: a point that meets it exists), above the largest
limit whose optimum stays under v* (a lower bound, as far as the searches are the best under their limits).  The
speeds are ``--fraction`` of the v_x of each ``--of`` file (by default 0.95 of the upper body's fastest strike and
fastest pitch).  By default each search is pattern search from known optima (``--start-from``: every point of the
files given, result, timing, front or fronts files or a search's ``levels.jsonl``, each point once), as the upper
body's front is (docs/upper-body.md 10.7).

``--check`` then steps each answer's optimum again by MuJoCo C at 1e-5 s (``reference.fine_check``) and writes the
table with C's readings; it reads the fronts the run wrote, so a GPU's fronts are checked on any CPU.  Each search
checkpoints in ``DIR/searches/`` as its units end (the start points, each polish: ``studies.fronts``'s checkpoints), so
a run stopped (a GPU call's time limit) and started again with the same arguments goes on from there; the folder goes
once ``fronts.json`` is written.

Across processes (``--coordinator``, ``--num-processes``, ``--process-id``: JAX's multi-process runtime, as ``pitchjax
sweep`` takes them), each process searches every ``num-processes``-th band side by side and writes its fronts to
``DIR/shares/``; once every share is there, process 0 writes the fronts, table and figure.  ``DIR`` must be a folder
every process sees.  A share written is read again by a run that goes on, not searched again.

    python benchmarks/band_fronts.py --angle shoulder_abduction --levels=-20,-10,0,10,20,30 --limits 30,40,50
        --start-from FILE... --out DIR [--budget N] [--polish N] [--by trunk_lateral_tilt --by-levels=-10,0,10]
    python benchmarks/band_fronts.py ... --coordinator HOST:PORT --num-processes N --process-id I   # one per process
    python benchmarks/band_fronts.py --check --out DIR

Writes ``DIR/fronts.json``, ``DIR/table.md`` and ``DIR/figure.png`` (the fronts and the least varus at each speed
against the level; for a map, the least varus at each speed over the two angles' levels).
"""

import argparse
import dataclasses
import itertools
import json
import pathlib
import shutil
import time

import jax
import numpy as np

import pitchjax
from pitchjax import loads, objective, reference, results, solve, studies, sweeps, timings

_RESULTS = pathlib.Path(__file__).resolve().parent / "results"
_VARUS = loads.NAMES.index("elbow_varus")
# The upper body's fastest strike and fastest pitch (docs/upper-body.md 10.6 and 10.3).
_OF = (
  _RESULTS / "upper_body" / "strike_warm" / "more" / "benchmarks_results_upper_body_vx_s0_r5_rom45.json",
  _RESULTS / "upper_body" / "cmaes_cpu" / "vx_s5.json",
)


def _speed_of(path) -> float:
  """The v_x (m/s) a result file (or a best-known file) records."""
  doc = json.loads(pathlib.Path(path).read_text())
  return float(doc["ball_velocity"][0] if "ball_velocity" in doc else doc["ball_velocity_x"])


def _point(p: studies.Point) -> dict:
  return {
    "limit": None if np.isinf(p.limit) else p.limit,
    "vx": p.vx,
    "peak": p.peak,
    "feasible": p.feasible,
    "taken_from": p.taken_from,
    "searched": [None if np.isnan(v) else v for v in p.searched],
    "rollouts": p.result.n_rollouts,
    "timings": np.asarray(timings.as_array(p.result.timings), dtype=float).tolist(),
  }


def least(points: list[dict], speed: float):
  """The least varus peak among ``points``' feasible optima at ``speed`` or faster, that point, and the largest
  limit whose optimum is slower (a lower bound; None if the tightest reaches it); (None, None, bound) if none does."""
  fast = [p for p in points if p["feasible"] and p["vx"] >= speed]
  slow = [p["limit"] for p in points if p["limit"] is not None and not (p["feasible"] and p["vx"] >= speed)]
  below = max(slow, default=None)
  if not fast:
    return None, None, below
  best = min(fast, key=lambda p: p["peak"])
  return best["peak"], best, below


def known_least(model, doc, files) -> dict:
  """Per (front's label, speed) of ``doc``, the least varus peak among the points of ``files`` (any search's results,
  ``front_check``'s reader) feasible in that front's band with v_x at the speed or faster, and its file; or None.

  Evidence against the fronts' answers: a known point below one is a search that fell short."""
  import front_check  # beside this script, on the path when it runs as one

  x, names = front_check.known_points(files, model.n_timings)
  # One problem for every band (each eval gives its own): it reads the angles at release if any front holds one.
  banded = next((_band(doc, f) for f in doc["fronts"] if f["level"] is not None), None)
  problem = solve.objective_of(model, solve.preset("default", load_limits={"elbow_varus": 1.0}, release_limits=banded))
  peak = np.where(np.arange(loads.SIZE) == _VARUS, 0.0, np.inf)  # varus "limited" to 0: its excess is its peak
  out = {}
  for f in doc["fronts"]:
    band = _band(doc, f)
    bands = objective.free_bands(model.definition) if band is None else objective.release_bounds(model.definition, band)
    ev = problem.eval(x, load_limits=peak, release_bands=bands)
    varus = np.asarray(ev.load)[:, _VARUS]
    ok = np.asarray(objective.feasible_within_tolerance(ev._replace(load=np.zeros_like(ev.load))))  # no varus limit
    vx = np.asarray(ev.ball_velocity)[:, 0]
    for v in doc["speeds"]:
      k = np.flatnonzero(ok & (vx >= v))
      best = None if not k.size else k[int(np.argmin(varus[k]))]
      out[(f["label"], v)] = None if best is None else (float(varus[best]), names[best])
  return out


def _angles(doc) -> list[str]:
  """The angles ``doc``'s bands hold: ``--angle``, and ``--by`` for a map."""
  return [doc["angle"], *([doc["by"]] if doc.get("by") else [])]


def _band(doc, front) -> dict | None:
  """The release band of one of ``doc``'s fronts (``{angle: (lo, hi)}``, an angle each), None for the front without
  one."""
  if front["level"] is None:
    return None
  parts = front["label"].split(", ")
  return {a: tuple(map(float, part.split(" to "))) for a, part in zip(_angles(doc), parts, strict=True)}


def _check(model, point) -> dict:
  check = reference.fine_check(model, np.asarray(point["timings"]))
  return {
    "c_vx": float(check.ball_vel[0]),
    "c_varus": float(check.load_peak[_VARUS]),
    "c_torque_excess": float(check.torque.max()),
    "c_rom_excess": float(check.rom.max()),
  }


def _table(doc, checks, known=None) -> list[str]:
  speeds = doc["speeds"]
  lines = [
    f"# Elbow varus against {' and '.join(_angles(doc))} at release: a front in each band (benchmarks/band_fronts.py)",
    "",
    f"Searched on: {doc['searched_on']}; {doc['rollouts']} rollouts in {doc['wall_time']:.0f} s. Limits on the "
    f"elbow's varus (N m): {', '.join(f'{v:g}' for v in doc['limits'])}. Each search: {doc['method']}.",
    "",
    "## The fronts: v_x (m/s) under each limit (peak varus, N m); -: none feasible",
    "",
    "| band (deg) | " + " | ".join(f"{v:g}" for v in doc["limits"]) + " | none |",
    "| --- | " + " | ".join("---" for _ in doc["limits"]) + " | --- |",
  ]
  for f in doc["fronts"]:
    cells = [f"{p['vx']:.2f} ({p['peak']:.0f})" if p["feasible"] else "-" for p in f["points"]]
    lines.append(f"| {f['label']} | " + " | ".join(cells) + " |")
  lines += [
    "",
    "## The least varus at each speed",
    "",
    "Upper bound: the least peak among the front's feasible optima at the speed or faster (MuJoCo C at 1e-5 s "
    "beside it, with C's v_x and its torque and ROM excesses, where checked); lower bound: the largest limit "
    "whose optimum is slower. Known: the least peak among the points any search wrote (`--known`) that meet the "
    "band and throw at the speed or faster (the search's rollout), where given.",
    "",
    "| band (deg) | speed (m/s) | least varus (N m) | above (N m) | at v_x (m/s) | C: v_x, varus, torque, ROM | "
    "known: least varus (N m), from |",
    "| --- | --- | --- | --- | --- | --- | --- |",
  ]
  for f in doc["fronts"]:
    for v in speeds:
      peak, point, below = least(f["points"], v)
      k = None if known is None else known[(f["label"], v)]
      them = "" if known is None else ("none" if k is None else f"{k[0]:.1f}, {k[1]}")
      if point is None:
        lines.append(f"| {f['label']} | {v:.2f} | not reached | {below:g} | | | {them} |")
        continue
      c = checks.get((f["label"], v))
      where = (
        ""
        if c is None
        else (f"{c['c_vx']:.3f}, {c['c_varus']:.1f}, {c['c_torque_excess']:.2f} N m, {c['c_rom_excess']:.3f} deg")
      )
      lines.append(
        f"| {f['label']} | {v:.2f} | {peak:.1f} | {'-' if below is None else f'{below:g}'} | {point['vx']:.3f} | "
        f"{where} | {them} |"
      )
  if doc.get("by"):
    for v in speeds:
      rows, cols, grid = _map(doc, v)
      lines += [
        "",
        f"## The map at {v:.2f} m/s: the least varus (N m) by {doc['angle']} (rows) and {doc['by']} (columns), band "
        "centres (deg); -: not reached",
        "",
        "| | " + " | ".join(f"{c:g}" for c in cols) + " |",
        "| --- | " + " | ".join("---" for _ in cols) + " |",
        *(
          f"| {r:g} | " + " | ".join("-" if np.isnan(g) else f"{g:.1f}" for g in row) + " |"
          for r, row in zip(rows, grid, strict=True)
        ),
      ]
  return lines


def _map(doc, speed):
  """A map's levels of ``--angle`` (rows) and ``--by`` (columns), and the least varus at ``speed`` in each cell (NaN
  where its front does not reach it)."""
  banded = [f for f in doc["fronts"] if f["level"] is not None]
  rows = sorted({f["level"][0] for f in banded})
  cols = sorted({f["level"][1] for f in banded})
  grid = np.full((len(rows), len(cols)), np.nan)
  for f in banded:
    peak = least(f["points"], speed)[0]
    grid[rows.index(f["level"][0]), cols.index(f["level"][1])] = np.nan if peak is None else peak
  return rows, cols, grid


def _figure(doc, path):
  import matplotlib

  matplotlib.use("Agg")
  from matplotlib import pyplot as plt

  if doc.get("by"):
    _map_figure(doc, plt, path)
    return
  fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
  for f in doc["fronts"]:
    pts = [p for p in f["points"] if p["feasible"] and p["limit"] is not None]
    axes[0].plot([p["limit"] for p in pts], [p["vx"] for p in pts], "o-", label=f["label"])
  axes[0].set_xlabel("limit on |elbow varus| (N m)")
  axes[0].set_ylabel("best v_x (m/s)")
  axes[0].legend(fontsize=7)
  banded = [f for f in doc["fronts"] if f["level"] is not None]
  for v in doc["speeds"]:
    peaks = [least(f["points"], v)[0] for f in banded]  # a gap where the band's front does not reach v
    axes[1].plot(
      [f["level"] for f in banded],
      [np.nan if p is None else p for p in peaks],
      "s--",
      label=f"at {v:.2f} m/s or faster",
    )
  axes[1].set_xlabel(f"{doc['angle']} at release, band centre (deg)")
  axes[1].set_ylabel("least peak |elbow varus| found (N m)")
  axes[1].legend(fontsize=7)
  for ax in axes:
    ax.grid(alpha=0.3)
  fig.savefig(path, dpi=120)
  plt.close(fig)


def _map_figure(doc, plt, path):
  """A map's figure: the least varus at each speed over the two angles' bands, a panel a speed."""
  fig, axes = plt.subplots(1, len(doc["speeds"]), figsize=(5 * len(doc["speeds"]), 4), constrained_layout=True)
  for ax, v in zip(np.atleast_1d(axes), doc["speeds"], strict=True):
    rows, cols, grid = _map(doc, v)
    ax.set_facecolor("0.85")  # a cell whose front does not reach the speed
    image = ax.imshow(grid, origin="lower", cmap="viridis", aspect="auto")
    for (i, j), g in np.ndenumerate(grid):
      reached = not np.isnan(g)
      ax.text(j, i, f"{g:.0f}" if reached else "-", ha="center", va="center", color="w" if reached else "k", fontsize=8)
    ax.set_xticks(range(len(cols)), [f"{c:g}" for c in cols])
    ax.set_yticks(range(len(rows)), [f"{r:g}" for r in rows])
    ax.set_xlabel(f"{doc['by']} at release, band centre (deg)")
    ax.set_ylabel(f"{doc['angle']} at release, band centre (deg)")
    ax.set_title(f"least peak |elbow varus| found (N m), {v:.2f} m/s or faster", fontsize=9)
    fig.colorbar(image, ax=ax)
  fig.savefig(path, dpi=120)
  plt.close(fig)


def _write(doc, out, checks, known=None):
  results.write_atomic(out / "table.md", "\n".join(_table(doc, checks, known)) + "\n")
  _figure(doc, out / "figure.png")
  print((out / "table.md").read_text())


def _progress(every=50):
  """A line every ``every`` batches: the phase, the searches done and the rollouts so far."""
  batches = 0

  def report(phase, done, total, rollouts, seconds):
    nonlocal batches
    batches += 1
    if batches % every == 0 or done == total:
      print(f"[{phase}] {done}/{total} searches done, {rollouts} rollouts in {seconds:.0f} s", flush=True)

  return report


def _run(args, parser, out):
  model = pitchjax.load_model(args.model)
  angles = [args.angle, *([args.by] if args.by else [])]
  for flag, angle in zip(("--angle", "--by")[: len(angles)], angles, strict=True):
    if angle not in model.definition.release_angles:
      parser.error(f"{flag} must be one of {model.definition.release_angles}, got {angle!r}")
  if args.by == args.angle:
    parser.error("--by must be another angle than --angle")
  try:
    grids = [[float(v) for v in levels.split(",")] for levels in (args.levels, args.by_levels)[: len(angles)]]
    limits = [float(v) for v in args.limits.split(",")]
  except ValueError:
    parser.error("--levels, --by-levels and --limits take comma-separated numbers")
  cells = list(itertools.product(*grids))  # a level of each angle: a band, or a cell of the map
  import front_check  # beside this script, on the path when it runs as one

  try:
    starts = tuple(map(tuple, front_check.start_points(args.start_from, model.n_timings).tolist()))
  except ValueError as e:
    parser.error(f"--start-from: {e}")
  base = solve.preset(args.preset, method="patternsearch", polish=args.polish, start_points=starts, budget=args.budget)
  solve.check_start_points(model, base)
  hw = args.half_width
  bands = [None, *({a: (v - hw, v + hw) for a, v in zip(angles, cell, strict=True)} for cell in cells)]
  configs = [dataclasses.replace(base, release_limits=b) for b in bands]
  speeds = [args.fraction * _speed_of(f) for f in args.of]
  entries = [
    {
      "level": None if b is None else (cell[0] if len(cell) == 1 else list(cell)),
      "label": "none" if b is None else ", ".join(f"{b[a][0]:g} to {b[a][1]:g}" for a in angles),
    }
    for b, cell in zip(bands, [None, *cells], strict=True)
  ]
  shared = _share(out, configs, entries, limits, model)
  if shared is None:
    return None  # another process writes the fronts
  fronts, wall = shared
  env = results.environment()
  d, v = env["device"], env["versions"]
  processes = f", {jax.process_count()} processes" if jax.process_count() > 1 else ""
  doc = {
    "angle": args.angle,
    "by": args.by,
    "model": args.model,
    "limits": limits,
    "speeds": speeds,
    "of": [str(f) for f in args.of],
    "method": f"pattern search (MATLAB's rules, the paper's cost) from the best {args.polish} of "
    f"{len(starts)} start points, at most {args.budget} rollouts a search, warm starts included",
    "searched_on": f"{d['kind']} ({d['platform']}) x {d['count']}{processes}, jax {v['jax']}, mujoco {v['mujoco']}",
    "rollouts": int(sum(p["rollouts"] for f in fronts for p in f["points"])),
    "wall_time": wall,  # the slowest process's: a run resumed from checkpoints counts its own
    "fronts": fronts,
  }
  results.write_json(out / "fronts.json", doc)
  for folder in ("searches", "shares"):  # the fronts written: nothing left to resume
    shutil.rmtree(out / folder)
  return doc


def _share(out, configs, entries, limits, model):
  """This process's share of the fronts (``sweeps.share``: every ``process_count``-th band), searched side by side
  and written to ``DIR/shares/``; on process 0, once every process's is there, every front in the bands' order and
  the slowest share's wall time; None on the others.  A share already written is read, not searched again."""
  index, count = jax.process_index(), jax.process_count()
  path = out / "shares" / f"{index}_of_{count}.json"
  if not path.exists():
    mine = sweeps.share(len(configs))
    t0 = time.perf_counter()
    searches = [configs[k] for k in mine]
    checkpoints = out / "searches" / f"{index}_of_{count}"
    found = (
      studies.fronts(model, "elbow_varus", limits, searches, progress=_progress(), checkpoints=checkpoints)
      if mine
      else []
    )
    fronts = [entries[k] | {"points": [_point(p) for p in f.points]} for k, f in zip(mine, found, strict=True)]
    path.parent.mkdir(exist_ok=True)
    results.write_json(path, {"bands": mine, "fronts": fronts, "wall_time": time.perf_counter() - t0})
  sweeps.barrier("band_fronts done")
  if index:
    return None
  shares = [json.loads((out / "shares" / f"{i}_of_{count}.json").read_text()) for i in range(count)]
  by_band = dict(kv for share in shares for kv in zip(share["bands"], share["fronts"], strict=True))
  return [by_band[k] for k in range(len(configs))], max(share["wall_time"] for share in shares)


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--out", required=True, help="the folder of fronts.json, table.md and figure.png")
  parser.add_argument("--check", action="store_true", help="step the answers of DIR/fronts.json in MuJoCo C")
  parser.add_argument(
    "--known", nargs="+", default=None, metavar="FILE", help="with --check: the least varus among these files' points"
  )
  parser.add_argument("--model", default="upper-body")
  parser.add_argument("--angle", default="shoulder_abduction", help="a joint's angle, or a trunk tilt")
  parser.add_argument(
    "--levels", default="-20,-10,0,10,20,30", help="band centres (deg, the model's coordinates; --levels=-20,...)"
  )
  parser.add_argument("--by", default=None, help="a second angle: a band for each pair of levels (a map)")
  parser.add_argument("--by-levels", default="-10,0,10,20,30", help="with --by: its band centres (deg)")
  parser.add_argument("--half-width", type=float, default=5.0, help="each band is level +- this (deg)")
  parser.add_argument("--limits", default="25,30,35,40,45,50,55,60", help="limits on |elbow varus| (N m)")
  parser.add_argument(
    "--start-from",
    nargs="+",
    default=None,
    metavar="FILE",
    help="files of points (front_check.known_points reads them)",
  )
  parser.add_argument("--polish", type=int, default=3, help="pattern search from the best N start points")
  parser.add_argument("--budget", type=int, default=20000, help="the most rollouts of each search")
  parser.add_argument("--preset", choices=solve.PRESETS, default="default")
  parser.add_argument("--fraction", type=float, default=0.95, help="the speeds: this fraction of each --of's v_x")
  parser.add_argument("--of", nargs="+", default=[str(f) for f in _OF], metavar="FILE", help="result files")
  parser.add_argument("--coordinator", metavar="HOST:PORT", default=None, help="JAX's multi-process coordinator")
  parser.add_argument("--num-processes", type=int, default=None, help="with --coordinator: the processes in all")
  parser.add_argument("--process-id", type=int, default=None, help="with --coordinator: this process's index")
  args = parser.parse_args()
  out = pathlib.Path(args.out)
  if args.check:
    doc = json.loads((out / "fronts.json").read_text())
    model = pitchjax.load_model(doc["model"])
    checks = {}
    for f in doc["fronts"]:
      for v in doc["speeds"]:
        point = least(f["points"], v)[1]
        if point is not None:
          checks[(f["label"], v)] = _check(model, point)
    known = None if args.known is None else known_least(model, doc, args.known)
  else:
    if not args.start_from:
      parser.error("--start-from FILE... is needed to search (or --check a run's fronts)")
    try:
      sweeps.initialize(args.coordinator, args.num_processes, args.process_id)
    except ValueError as e:
      parser.error(str(e))
    out.mkdir(parents=True, exist_ok=True)
    doc, checks, known = _run(args, parser, out), {}, None
    if doc is None:
      return
  _write(doc, out, checks, known)


if __name__ == "__main__":
  main()
