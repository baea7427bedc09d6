"""What each model parameter is worth at the best known optimum, and the two checks of it.

``pitchjax.sensitivity.parameters`` at the best known optimum
(``results/best_known.json``): d v_x per 1 % of every parameter whose value is
not 0, at fixed timings and re-optimized (the envelope theorem), ranked, and
the tornado figure.  Then:

* the fixed-timings reading of ``--check`` parameters against central
  differences in float64: each a model rebuilt with the parameter changed by
  +-``--step`` (``pitchjax.model.scaled`` with host floats, every rollout
  compiled anew), not the traced program the derivative came from;
* the re-optimized reading of the same parameters against re-optimizing at
  +-2 %: pattern search from the optimum on the changed model with a first
  mesh of about 1 ms (the local optimum the envelope theorem speaks of), and
  with ``--full`` the default search from scratch as well (minutes each on a
  CPU).

    python benchmarks/sensitivity.py [--check H_FLX.t_max,trunk_rotation.qdot0,forearm.mass] [--full]
        [--out benchmarks/results/sensitivity.md]
"""

import argparse
import dataclasses
import pathlib
import time

import jax

import pitchjax
from pitchjax import model as model_lib
from pitchjax import plots, results, sensitivity, sim, solve, timings

_RESULTS = pathlib.Path(__file__).parent / "results"
_REOPTIMIZE = 0.02  # the issue's +-2 %
# The local re-optimization's first mesh: 1/64 of each timing's scale (about 1 ms), so that pattern search
# climbs to the optimum nearest the old one; MATLAB's mesh of 1 (16 ms) walks off to another basin.
_LOCAL_MESH = 1 / 64


def _vx_central(name, x, step):
  """d v_x per 1 % of ``name`` by central differences in float64, each side a model of its own."""
  with jax.enable_x64(True):
    arm = pitchjax.load_model()
    vx = [
      float(sim.simulate(model_lib.scaled(arm, {name: 1.0 + s}), x, validate=False).ball_vel[-1, 0])
      for s in (step, -step)
    ]
  return 0.01 * (vx[0] - vx[1]) / (2 * step)


def _reoptimized(arm, name, x, full: bool):
  """v_x re-optimized with ``name`` at -2 % and +2 %: pattern search from ``x``, and the default search if ``full``."""
  out = {}
  for sign in (-1, 1):
    changed = model_lib.scaled(arm, {name: 1.0 + sign * _REOPTIMIZE})
    config = solve.preset("default")
    local_config = dataclasses.replace(config, initial_mesh_size=_LOCAL_MESH)
    (local,) = solve.SideBySide(changed, [local_config]).polish({0: x}, "patternsearch")
    out["local", sign] = float(local.trajectory.ball_vel[-1, 0])
    if full:
      out["full", sign] = float(solve.optimize(changed, config).trajectory.ball_vel[-1, 0])
  return out


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--check", default="H_FLX.t_max,trunk_rotation.qdot0,forearm.mass")
  parser.add_argument("--step", type=float, default=1e-4, help="central differences' relative step")
  parser.add_argument("--full", action="store_true", help="also re-optimize with the default search from scratch")
  parser.add_argument("--out", default="benchmarks/results/sensitivity.md")
  args = parser.parse_args()
  arm = pitchjax.load_model()
  best = timings.as_array(timings.load(_RESULTS / "best_known.json"))
  t0 = time.perf_counter()
  s = sensitivity.parameters(arm, best)
  compile_s = time.perf_counter() - t0
  t0 = time.perf_counter()
  sensitivity.parameters(arm, best)
  run_s = time.perf_counter() - t0
  figure = pathlib.Path(args.out).with_suffix(".png")
  plots.tornado(s).savefig(figure, dpi=120)

  lines = [
    "# What each model parameter is worth (benchmarks/sensitivity.py)",
    "",
    results.header(),
    f"At the best known optimum (results/best_known.json), v_x {s.vx:.3f} m/s; {len(s.names)} parameters "
    f"(the model's parameters, Definition.parameters, whose value is not 0), forward mode: {compile_s:.1f} s with "
    f"its compile, {run_s:.2f} s a call.",
    f"Active constraints: {', '.join(s.active)}; multipliers (m/s per deg or N m): "
    f"{', '.join(f'{v:.4f}' for v in s.multipliers)}; stationarity residual {s.residual:.3f} of |grad v_x| "
    "in the free timings.",
    f"Figure: {figure.name}.",
    "",
    *sensitivity.parameter_table(s, arm),
    "",
    f"## Checks ({', '.join(args.check.split(','))})",
    "",
    f"Fixed timings: central differences in float64, +-{args.step:g} relative, each side a model of its own. "
    f"Re-optimized: v_x at -{_REOPTIMIZE:.0%} and +{_REOPTIMIZE:.0%}, pattern search from the optimum on the "
    "changed model" + (" and the default search from scratch" if args.full else "") + "; per 1 %: the difference "
    f"over {2 * _REOPTIMIZE / 0.01:g}.",
    "",
    "| parameter | fixed: derivative | fixed: central differences | re-optimized: envelope | "
    "re-optimized: pattern search from the optimum | v_x at -2 % / +2 % (local) |"
    + (" re-optimized: default search | v_x at -2 % / +2 % (default search) |" if args.full else ""),
    "| --- | --- | --- | --- | --- | --- |" + (" --- | --- |" if args.full else ""),
  ]
  for name in args.check.split(","):
    i = s.names.index(name)
    central = _vx_central(name, best, args.step)
    r = _reoptimized(arm, name, best, args.full)
    slope = {k: (r[k, 1] - r[k, -1]) / (2 * _REOPTIMIZE / 0.01) for k in ("local", "full") if (k, 1) in r}
    row = (
      f"| {name} | {s.fixed[i]:+.4f} | {central:+.4f} | {s.optimum[i]:+.4f} | {slope['local']:+.4f} | "
      f"{r['local', -1]:.3f} / {r['local', 1]:.3f} |"
    )
    if args.full:
      row += f" {slope['full']:+.4f} | {r['full', -1]:.3f} / {r['full', 1]:.3f} |"
    lines.append(row)
    print(row, flush=True)
  results.write_table(args.out, lines)


if __name__ == "__main__":
  main()
