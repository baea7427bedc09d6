"""The shipped sweeps' figures and tables, from their ``sweep.csv`` (``pitchjax sweep``'s output).

* ``duration``: the best v_x and the release angles against the simulated
  duration, beside the paper's 60 ms (section III.A);
* ``height``: the best v_x, the elbow's varus peak and the shoulder's proximal
  force against body height at constant body-mass index;
* ``strength``: the best v_x for each scale of the MTGs' T_max and omega_max
  (a table only).

Each sweep present under ``--results`` gets ``NAME.md`` there, and the first two ``NAME.png``.

    python benchmarks/sweep_figures.py [--results benchmarks/results/sweeps]
"""

import argparse
import pathlib

import numpy as np

from pitchjax import paper, plots, results, sweeps

_RELEASE = tuple(
  f"release_{j}_deg" for j in ("trunk_rotation", "shoulder_horizontal", "shoulder_rotation", "elbow", "wrist")
)
_FIGURES = {
  "duration": dict(
    x="duration",
    x_label="simulated duration t_final (s)",
    panels=[("v_x (m/s)", ["vx"]), ("joint angle at release (deg)", list(_RELEASE))],
    title="The best v_x and the release angles against the simulated duration",
    marks=[(paper.DURATION, " the paper's 0.06 s")],
  ),
  "height": dict(
    x="height",
    x_label="body height (m), body-mass index 24.08 kg/m^2",
    panels=[
      ("v_x (m/s)", ["vx"]),
      ("elbow varus peak (N m)", ["elbow_varus_peak"]),
      ("shoulder proximal force peak (N)", ["shoulder_proximal_force_peak"]),
    ],
    title="The best v_x and the loads against body height (strength with body mass)",
    marks=[(paper.REFERENCE_HEIGHT, " the paper's athlete")],
  ),
}


def _table(rows, columns) -> list[str]:
  lines = ["| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]
  return lines + ["| " + " | ".join(r[c] for c in columns) + " |" for r in rows]


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--results", default="benchmarks/results/sweeps")
  args = parser.parse_args()
  folder = pathlib.Path(args.results)
  columns = ["name", "vx", "ball_speed", "feasible", *_RELEASE, "elbow_varus_peak", "n_rollouts", "wall_time"]
  for name in ("duration", "height", "strength"):
    path = folder / name / "sweep.csv"
    if not path.is_file():
      continue
    rows = sweeps.read_table(path)
    lines = [f"# The {name} sweep (benchmarks/sweeps/{name}.toml)", "", results.header(), ""]
    if name in _FIGURES:
      plots.sweep(rows, **_FIGURES[name]).savefig(folder / f"{name}.png", dpi=120)
      lines += [f"Figure: {name}.png.", ""]
      vx = sweeps.column(rows, "vx")
      lines += [f"v_x from {vx.min():.3f} to {vx.max():.3f} m/s (best at {rows[int(np.argmax(vx))]['name']}).", ""]
    lines += _table(rows, columns)
    results.write_table(folder / f"{name}.md", lines)
    print(f"wrote {name}.md" + (f" and {name}.png" if name in _FIGURES else ""))


if __name__ == "__main__":
  main()
