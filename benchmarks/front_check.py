"""A speed-load front's points stepped again by MuJoCo C at 1e-5 s (``reference.fine_check``), beside the search's.

For each point of ``pitchjax tradeoff --out DIR``'s ``front.json``: its limit, v_x and the limited component's peak
as the search's rollout read them and as MuJoCo C reads them, C's torque and ROM excesses, and whether C's peak meets
the limit within the report tolerance (``objective.REPORT_TOLERANCE``'s load term).  A front is checked only if every
point is; the table says which are not.

    python benchmarks/front_check.py benchmarks/results/upper_body/front_warm

Writes ``DIR/check.md`` and ``DIR/check.png`` (v_x against the limit, the search's and C's; the component's peak
against the limit).
"""

import argparse
import json
import pathlib

import numpy as np

import pitchjax
from pitchjax import athlete, loads, objective, reference, results, timings


def _check(point: dict, component: str) -> dict:
  """A front's point (``front.json``'s entry), read by its search and by MuJoCo C at 1e-5 s."""
  saved = point.get("athlete")  # fronts written before a result named its model and athlete are the paper's
  model = pitchjax.load_model(point.get("model", "paper"), athlete=None if saved is None else athlete.from_dict(saved))
  t = point["timings"]
  x = np.asarray(timings.as_array(timings.Timings(np.asarray(t["t_on"]), np.asarray(t["t_off"]))), float)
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


def _table(rows, folder, component, searched) -> list[str]:
  unit = loads.COMPONENTS[component].unit
  ok = all(
    r["c_meets"]
    and r["c_torque_excess"] <= objective.REPORT_TOLERANCE["torque"]
    and r["c_rom_excess"] <= objective.REPORT_TOLERANCE["rom"]
    for r in rows
  )
  lines = [
    f"# {folder.name}: each point of the front stepped again by MuJoCo C at 1e-5 s (benchmarks/front_check.py)",
    "",
    f"Searched on: {searched}. Checked on: {results.header()}",
    "",
    f"| limit on {component} ({unit}) | v_x (m/s): search, C | peak ({unit}): search, C | C meets the limit | "
    "C: torque, ROM excess | feasible (search) | taken from | rollouts |",
    "| --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  for r in rows:
    limit = "none" if np.isinf(r["limit"]) else f"{r['limit']:g}"
    taken = "" if r["taken_from"] is None else f"{r['taken_from']:g}"
    lines.append(
      f"| {limit} | {r['vx']:.3f}, {r['c_vx']:.3f} | {r['peak']:.2f}, {r['c_peak']:.2f} | {r['c_meets']} | "
      f"{r['c_torque_excess']:.3f} N m, {r['c_rom_excess']:.4f} deg | {r['feasible']} | {taken} | {r['rollouts']} |"
    )
  vx = [r["c_vx"] for r in rows]
  monotone = bool(np.all(np.diff(vx) >= -1e-3))
  lines += [
    "",
    f"Every point within the report tolerances in C: {ok}. v_x in C non-decreasing with the limit (to 1e-3 m/s): "
    f"{monotone}.",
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
  axes[0].plot(at, [r["vx"] for r in limited], "o-", label="search")
  axes[0].plot(at, [r["c_vx"] for r in limited], "kx", label="MuJoCo C, 1e-5 s")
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
  text = "\n".join(_table(rows, folder, component, searched))
  (folder / "check.md").write_text(text + "\n")
  _figure(rows, component, folder / "check.png")
  print(text)


if __name__ == "__main__":
  main()
