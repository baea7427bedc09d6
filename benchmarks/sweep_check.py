"""A sweep's optima stepped again by MuJoCo C at 1e-5 s (``reference.fine_check``), beside the search's readings.

For each variant of a sweep's folder (``pitchjax sweep``'s ``variants/NAME/result.json``): v_x, the angle its band
holds at release (if any), the elbow's varus moment (its largest varus, + in ``pitchjax.loads``' signs, and its
largest magnitude either way), as the search's rollout and as MuJoCo C read them, and C's torque and ROM excesses.
Where the variants hold one angle, ``--paths`` adds release_bands.py's nearest optima through bands of the same angle
(their ``levels.jsonl``) to the figure of v_x and varus against that angle.

    python benchmarks/sweep_check.py benchmarks/results/sweeps/trunk_tilt \\
        [--paths benchmarks/results/release_bands/trunk_lateral_tilt ...]

Writes ``DIR/check.md`` and, for a sweep of bands, ``DIR/check.png``.
"""

import argparse
import json
import pathlib

import numpy as np

import pitchjax
from pitchjax import athlete, loads, objective, reference, results, sim, timings

_VARUS = loads.NAMES.index("elbow_varus")


def _check(path: pathlib.Path) -> dict:
  """A variant's optimum, read by its search and by MuJoCo C at 1e-5 s."""
  doc = json.loads(path.read_text())
  model = pitchjax.load_model(doc["model"], athlete=athlete.from_dict(doc["athlete"]))
  x = np.asarray(timings.as_array(timings.load(path)), float)
  check = reference.fine_check(model, x, doc["duration"])
  bands = objective.check_release_limits(doc["config"]["release_limits"])
  held = next(iter(bands)) if len(bands) == 1 else None  # a sweep of two angles' bands tabulates by seed
  c_angles = np.asarray(sim.release_angles_deg(model, np.deg2rad(check.release_deg)))
  return {
    "name": doc["variant"]["name"],
    "seed": doc["config"]["seed"],
    "held": held,
    "band": bands.get(held),
    "angle": doc["release_angles_deg"].get(held),
    "c_angle": float(c_angles[model.definition.release_angles.index(held)]) if held else None,
    "vx": doc["ball_velocity"][0],
    "c_vx": float(check.ball_vel[0]),
    "feasible": doc["feasible"],
    "varus_max": float(np.load(path.parent / "trajectory.npz")["loads"][:, _VARUS].max()),  # at the steps' ends
    "varus_peak": doc["joint_loads"]["elbow_varus"]["peak"],  # the largest magnitude at any evaluation, signed
    "c_varus_abs": float(check.load_peak[_VARUS]),
    "c_torque_excess": float(check.torque.max()),
    "c_rom_excess": float(check.rom.max()),
    "rollouts": doc["n_rollouts"],
    "wall_time": doc["wall_time"],
    "environment": doc["environment"],
  }


def _table(rows, folder) -> list[str]:
  held = rows[0]["held"]
  d, v = rows[0]["environment"]["device"], rows[0]["environment"]["versions"]
  searched = f"{d['kind']} ({d['platform']}) x {d['count']}, jax {v['jax']}, mujoco {v['mujoco']}"
  wall = max(r["wall_time"] for r in rows)
  head = f"| variant | {held} at release (deg): search, C | " if held else "| variant | seed | "
  lines = [
    f"# {folder.name}: each optimum stepped again by MuJoCo C at 1e-5 s (benchmarks/sweep_check.py)",
    "",
    f"Searched on: {searched}; the wall time of the sweep {wall:.0f} s (side by side, one batch).",
    "",
    f"Checked on: {results.header()}",
    "",
    "Varus (N m): the elbow's largest varus moment (+, at the steps' ends), then its peak, the largest magnitude "
    "at any evaluation, signed (- a valgus moment), as the search's rollout read it, and its magnitude in C.",
    "",
    head + "v_x (m/s): search, C | feasible | varus: largest +; peak: search, C | C: torque, ROM excess | rollouts |",
    "| --- | --- | --- | --- | --- | --- | --- |",
  ]
  for r in rows:
    where = f"{r['angle']:.2f}, {r['c_angle']:.2f}" if held else str(r["seed"])
    lines.append(
      f"| {r['name']} | {where} | {r['vx']:.3f}, {r['c_vx']:.3f} | {r['feasible']} | {r['varus_max']:.1f}; "
      f"{r['varus_peak']:.1f}, {r['c_varus_abs']:.1f} | {r['c_torque_excess']:.2f} N m, "
      f"{r['c_rom_excess']:.3f} deg | {r['rollouts']} |"
    )
  vx = [r["c_vx"] for r in rows]
  lines += ["", f"v_x in C: {min(vx):.3f} to {max(vx):.3f} m/s, median {np.median(vx):.3f}."]
  return lines


def _figure(rows, paths, path):
  import matplotlib

  matplotlib.use("Agg")
  from matplotlib import pyplot as plt

  held = rows[0]["held"]
  levels = {}  # each path's feasible levels, by the angle it holds (the folder's)
  for folder in paths:
    found = [json.loads(line) for line in (folder / "levels.jsonl").read_text().splitlines()]
    levels[folder.name] = sorted((r for r in found if r["feasible"]), key=lambda r: r["angle"])
  fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.8), constrained_layout=True)
  panels = (("vx", "c_vx", "v_x at release (m/s)"), ("varus", "c_varus_abs", "peak |elbow varus| (N m)"))
  for ax, (path_key, key, label) in zip(axes, panels, strict=True):
    for name, path_rows in levels.items():
      ax.plot([r["angle"] for r in path_rows], [r[path_key] for r in path_rows], "o--", alpha=0.7, label=name)
    ax.plot([r["c_angle"] for r in rows], [r[key] for r in rows], "ks", label="a default search in each band")
    ax.set_xlabel(f"{held} at release (deg)")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
  axes[0].legend(fontsize=7)
  fig.savefig(path, dpi=120)
  plt.close(fig)


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("sweep", help="a sweep's folder (pitchjax sweep --out)")
  parser.add_argument("--paths", nargs="*", default=[], help="release_bands.py folders of the same angle")
  args = parser.parse_args()
  folder = pathlib.Path(args.sweep)
  files = sorted(folder.glob("variants/*/result.json"))
  if not files:
    parser.error(f"no variants/*/result.json under {folder}")
  rows = sorted(map(_check, files), key=lambda r: (r["band"] or [r["seed"]])[0])
  text = "\n".join(_table(rows, folder))
  (folder / "check.md").write_text(text + "\n")
  print(text)
  if rows[0]["held"] is not None:
    _figure(rows, [pathlib.Path(p) for p in args.paths], folder / "check.png")


if __name__ == "__main__":
  main()
