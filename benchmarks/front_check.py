"""A speed-load front's points stepped again by MuJoCo C at 1e-5 s (``reference.fine_check``), beside the search's.

For each point of ``pitchjax tradeoff --out DIR``'s ``front.json``: its limit, v_x and the limited component's peak
as the search's rollout read them and as MuJoCo C reads them, C's torque and ROM excesses, and whether C's peak meets
the limit within the report tolerance (``objective.REPORT_TOLERANCE``'s load term).  A front is checked only if every
point is; the table says which are not.

``--known FILE...`` (result, timing, ``front.json``, ``fronts.json`` or ``levels.jsonl`` files: every optimum found
on the model by any search) adds, per limit, the fastest of those points that the search's rollout finds feasible
under it (evaluated again under today's model, whatever their files say): a front's point slower than that is not
the best reachable under its limit.

    python benchmarks/front_check.py benchmarks/results/upper_body/front_warm [--known FILE...]

Writes ``DIR/check.md`` and ``DIR/check.png`` (v_x against the limit, the search's and C's; the component's peak
against the limit).
"""

import argparse
import json
import pathlib

import numpy as np

import pitchjax
from pitchjax import athlete, loads, objective, reference, results, solve, timings


def _check(point: dict, component: str) -> dict:
  """A front's point (``front.json``'s entry), read by its search and by MuJoCo C at 1e-5 s."""
  saved = point.get("athlete")  # fronts written before a result named its model and athlete are the paper's
  model = pitchjax.load_model(point.get("model", "paper"), athlete=None if saved is None else athlete.from_dict(saved))
  x = _vector(point["timings"])
  check = reference.fine_check(model, x, point["duration"])
  limit = np.inf if point["limit"] is None else point["limit"]
  c_peak = float(check.load_peak[loads.NAMES.index(component)])
  return {
    "limit": limit,
    "vx": point["ball_velocity"][0],
    "c_vx": float(check.ball_vel[0]),
    "peak": point["peak"],
    "c_peak": c_peak,
    "c_meets": bool(c_peak <= limit + objective.REPORT_TOLERANCE["load"]),
    "c_torque_excess": float(check.torque.max()),
    "c_rom_excess": float(check.rom.max()),
    "feasible": point["feasible"],
    "taken_from": point.get("taken_from"),
    "rollouts": point["n_rollouts"],
  }


def _vector(t) -> np.ndarray:
  """A timing vector (2 nm,) from a file's ``timings`` entry: ``{"t_on": [...], "t_off": [...]}`` or a flat list."""
  if isinstance(t, dict):
    t = timings.as_array(timings.Timings(np.asarray(t["t_on"]), np.asarray(t["t_off"])))
  return np.ravel(np.asarray(t, float))


def known_points(files, dim) -> tuple[np.ndarray, list[str]]:
  """The timing vectors (K, dim) of ``files`` (see the docstring) and, per vector, its file."""
  xs, names = [], []
  for path in map(pathlib.Path, files):
    if path.suffix == ".jsonl":
      found = [r["timings"] for r in map(json.loads, path.read_text().splitlines())]
    else:
      doc = json.loads(path.read_text())
      points = doc.get("points") or [p for f in doc.get("fronts", []) for p in f["points"]]
      found = [p["timings"] for p in points] if points else [timings.as_array(timings.load(path))]
    for x in map(_vector, found):
      if x.size == dim:
        xs.append(x)
        names.append(str(path))
  return np.array(xs), names


def start_points(files, dim) -> np.ndarray:
  """Every timing vector (K, dim) of ``files`` (``known_points``), each once: a search's starts.

  Raises:
    ValueError: none of the files holds one of ``dim`` timings.
  """
  x, _ = known_points(files, dim)
  if not len(x):
    raise ValueError(f"no timing vectors of {dim} timings in those files")
  return np.unique(x, axis=0)


def best_known(model, component, limits, files) -> list[tuple[float, str] | None]:
  """Per limit (inf: none), the fastest of ``files``' points feasible under it (the search's rollout) and its file,
  or None."""
  x, names = known_points(files, model.n_timings)
  finite = max(v for v in limits if np.isfinite(v))
  problem = solve.objective_of(model, solve.preset("default", load_limits={component: finite}))
  out = []
  for limit in limits:
    bound = np.full(loads.SIZE, np.inf) if np.isinf(limit) else loads.limit_vector({component: limit})
    ev = problem.eval(x, load_limits=bound)
    vx = np.where(objective.feasible_within_tolerance(ev), np.asarray(ev.ball_velocity)[:, 0], -np.inf)
    k = int(np.argmax(vx))
    out.append(None if not np.isfinite(vx[k]) else (float(vx[k]), names[k]))
  return out


def _table(rows, folder, component, searched, known=None) -> list[str]:
  unit = loads.COMPONENTS[component].unit
  feasible = [r for r in rows if r["feasible"]]  # a limit under which no search found a feasible point has none
  ok = all(
    r["c_meets"]
    and r["c_torque_excess"] <= objective.REPORT_TOLERANCE["torque"]
    and r["c_rom_excess"] <= objective.REPORT_TOLERANCE["rom"]
    for r in feasible
  )
  lines = [
    f"# {folder.name}: each point of the front stepped again by MuJoCo C at 1e-5 s (benchmarks/front_check.py)",
    "",
    f"Searched on: {searched}. Checked on: {results.header()}",
    "",
    f"| limit on {component} ({unit}) | v_x (m/s): search, C | peak ({unit}): search, C | C meets the limit | "
    "C: torque, ROM excess | feasible (search) | taken from | rollouts | best known under the limit (m/s), from |",
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  for k, r in enumerate(rows):
    limit = "none" if np.isinf(r["limit"]) else f"{r['limit']:g}"
    taken = "" if r["taken_from"] is None else f"{r['taken_from']:g}"
    best = "" if known is None else ("none feasible" if known[k] is None else f"{known[k][0]:.3f}, {known[k][1]}")
    lines.append(
      f"| {limit} | {r['vx']:.3f}, {r['c_vx']:.3f} | {r['peak']:.2f}, {r['c_peak']:.2f} | {r['c_meets']} | "
      f"{r['c_torque_excess']:.3f} N m, {r['c_rom_excess']:.4f} deg | {r['feasible']} | {taken} | {r['rollouts']} | "
      f"{best} |"
    )
  monotone = bool(np.all(np.diff([r["c_vx"] for r in feasible]) >= -1e-3))
  lines += [
    "",
    f"Every feasible point ({len(feasible)} of {len(rows)}) within the report tolerances in C: {ok}. Their v_x in C "
    f"non-decreasing with the limit (to 1e-3 m/s): {monotone}.",
  ]
  return lines


def _figure(rows, component, path):
  import matplotlib

  matplotlib.use("Agg")
  from matplotlib import pyplot as plt

  unit = loads.COMPONENTS[component].unit
  limited = [r for r in rows if np.isfinite(r["limit"])]
  free = [r for r in rows if not np.isfinite(r["limit"])]
  fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.8), constrained_layout=True)
  at = [r["limit"] for r in limited]
  ok = [r for r in limited if r["feasible"]]
  axes[0].plot([r["limit"] for r in ok], [r["vx"] for r in ok], "o-", label="search")
  axes[0].plot([r["limit"] for r in ok], [r["c_vx"] for r in ok], "kx", label="MuJoCo C, 1e-5 s")
  for r in (r for r in limited if not r["feasible"]):
    axes[0].axvline(r["limit"], color="r", ls=":", lw=1)
  if len(ok) < len(limited):
    axes[0].plot([], [], "r:", label="no feasible point found")
  for r in free:
    axes[0].axhline(r["c_vx"], color="0.5", ls="--", label=f"no limit ({r['c_peak']:.1f} {unit} at its optimum)")
  axes[0].set_ylabel("v_x at release (m/s)")
  axes[1].plot(at, [r["c_peak"] for r in limited], "kx", label="MuJoCo C's peak")
  axes[1].plot(at, at, "r:", label="the limit")
  axes[1].set_ylabel(f"peak |{component}| ({unit})")
  for ax in axes:
    ax.set_xlabel(f"limit on |{component}| ({unit})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
  fig.savefig(path, dpi=120)
  plt.close(fig)


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("front", help="a front's folder (pitchjax tradeoff --out)")
  parser.add_argument("--known", nargs="+", default=None, metavar="FILE", help="optima found by other searches")
  args = parser.parse_args()
  folder = pathlib.Path(args.front)
  if not (folder / "front.json").exists():
    parser.error(f"no front.json under {folder}")
  doc = json.loads((folder / "front.json").read_text())
  component = doc["component"]
  rows = sorted((_check(p, component) for p in doc["points"]), key=lambda r: r["limit"])
  env = doc["points"][0]["environment"]
  d, v = env["device"], env["versions"]
  searched = f"{d['kind']} ({d['platform']}) x {d['count']}, jax {v['jax']}, mujoco {v['mujoco']}"
  known = None
  if args.known:
    model = pitchjax.load_model(doc["points"][0].get("model", "paper"))
    known = best_known(model, component, [r["limit"] for r in rows], args.known)
  text = "\n".join(_table(rows, folder, component, searched, known))
  (folder / "check.md").write_text(text + "\n")
  _figure(rows, component, folder / "check.png")
  print(text)


if __name__ == "__main__":
  main()
