"""The constraints of an optimum checked finer than the search sees them: MuJoCo C at 1e-5 s.

For each timing file (by default the best known optimum, issue 18's, the
default's seed 0 and the best known while the torque limits were read on the
regular 0.5 ms grid), the default rollout's reading of each joint's peak net MTG torque
and range-of-motion excursion, beside MuJoCo C stepping the same MJCF with RK4
at 1e-5 s (``pitchjax.reference``, on the same switch-split grid): the peak,
how long the torque is over its limit, and when; the elbow's varus moment's
peak, and how far the ball misses the zone at the plate, from either's end
state.  Also, per optimum, when shoulder external rotation peaks (the end of
cocking) against IR's onset.

Each result file's optimum is checked on the arm and over the duration its
run had (the athlete and the duration it records; ``--athlete FILE`` for
every file instead): an athlete's on his arm, his torque limits.

    python benchmarks/constraints_check.py [--timings A.json [B.json ...]] [--athlete FILE]
        [--out benchmarks/results/constraints_check.md]

A sweep's optima: ``--timings DIR/variants/*/result.json``.
"""

import argparse
import json
import pathlib

import numpy as np

import pitchjax
from pitchjax import flight, loads, model, paper, reference, results, timings

_RESULTS = pathlib.Path(__file__).parent / "results"
_FINE_DT = 1e-5


def _default_runs():
  """The best known, issue 18's, the default's seed 0 (from the robustness log) and the old grid's best known, as
  ``{name: timings (14,)}``."""
  rows = [json.loads(line) for line in (_RESULTS / "robustness.jsonl").read_text().splitlines()]
  (seed0,) = [r for r in rows if r["config"] == "p03i2kr10t3k3" and r["seed"] == 0]

  def load(name):
    return timings.as_array(timings.load(_RESULTS / name))

  return {
    "best known (best_known.json)": load("best_known.json"),
    "best known in issue 18, walled swarms (best_known_issue18.json)": load("best_known_issue18.json"),
    "the default's seed 0 (robustness.jsonl)": np.array(seed0["timings"]),
    "best known on the regular grid (best_known_regular_grid.json)": load("best_known_regular_grid.json"),
  }


def _case(path, athlete):
  """A timing or result file's ``(timings (14,), athlete, duration (s))``: what its run had, unless ``athlete``.

  Raises:
    ValueError: a result of another model than the paper's (``sweep_check.py`` checks any model's).
  """
  doc = json.loads(pathlib.Path(path).read_text())
  if isinstance(doc, dict) and doc.get("model", model.PAPER.name) != model.PAPER.name:
    raise ValueError(f"{path} is of the {doc['model']} model: this check is the paper's arm's (sweep_check.py)")
  duration = doc.get("config", {}).get("duration", paper.DURATION) if isinstance(doc, dict) else paper.DURATION
  return timings.as_array(timings.load(path)), athlete or results.saved_athlete(path), duration


def _over(time, peak, limit):
  """Total time (ms) the fine rollout's |net MTG torque| is over ``limit``, and the first such time (ms)."""
  over = peak > limit
  if not over.any():
    return 0.0, None
  return 1e3 * float(np.sum(np.diff(time)[over])), 1e3 * float(time[:-1][over][0])


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--timings", nargs="+", help="timing or result files (default: see the docstring)")
  parser.add_argument(
    "--athlete", help="a TOML or JSON athlete for every file (default: each file's, else the paper's)"
  )
  parser.add_argument("--out", default="benchmarks/results/constraints_check.md")
  args = parser.parse_args()
  if args.timings:
    try:
      cases = {p: _case(p, args.athlete) for p in args.timings}
    except ValueError as e:
      parser.error(str(e))
  else:
    cases = {name: (x, args.athlete, paper.DURATION) for name, x in _default_runs().items()}
  lines = [
    "# Constraints checked at 1e-5 s (benchmarks/constraints_check.py)",
    "",
    results.header(),
    f"Rollout: the default ({pitchjax.sim.DEFAULT_INTEGRATOR}, {pitchjax.sim.DEFAULT_DT * 1e3:g} ms steps split at "
    f"the switches), float32. Reference: MuJoCo C, RK4 with the torques at every stage, steps of "
    f"{_FINE_DT:g} s split at the switches, float64. Peak: the largest |net MTG torque| at any evaluation; "
    "over: the time the reference's is above T_max.",
    "",
    "| optimum | athlete | duration (ms) | v_x (m/s) | reference v_x (m/s) | reference peak over T_max, largest (N m) "
    "| time over T_max, all joints (ms) | reference past the ROM, largest (deg) | elbow varus peak / reference (N m) "
    "| miss of the zone / reference (cm) |",
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
  ]
  details = []
  for name, (x, athlete, duration) in cases.items():
    arm = pitchjax.load_model(athlete=athlete)
    t_max = np.asarray(model.joint_t_max(arm.params), dtype=float)
    n_fine = int(round(duration / _FINE_DT))
    # A timing saved from a float32 search at a bound is the bound: float32's 0.06 is 1.3 ns short of it, and in
    # float64 a window closing there would leave a step after it, where a load jumps as the torque goes (docs/model.md).
    x = np.where(np.asarray(x, np.float32) == np.float32(duration), duration, np.asarray(x, dtype=float))
    traj = pitchjax.simulate(arm, x, duration=duration, validate=False, loads=True)
    ref = reference.rollout(arm, x, n_fine, duration / n_fine, "rk4", with_loads=True)
    varus = loads.NAMES.index("elbow_varus")
    varus_peaks = float(np.asarray(traj.load_peak)[:, varus].max()), float(ref.load_peak[:, varus].max())
    ends = ((traj.q[-1], traj.qdot[-1]), (ref.q[-1], ref.qdot[-1]))
    misses = [100 * flight.miss_from_state(arm, q_end, v_end) for q_end, v_end in ends]
    peak, ref_peak = np.asarray(traj.mtg_peak).max(axis=0), ref.mtg_peak.max(axis=0)
    q, q_ref = np.rad2deg(np.asarray(traj.q)), np.rad2deg(ref.q)
    rom = np.asarray(paper.ROM_DEG)
    past = max(0.0, float(np.max(np.maximum(q_ref - rom[:, 1], rom[:, 0] - q_ref))))
    over_all = sum(_over(ref.time, ref.mtg_peak[:, j], t_max[j])[0] for j in range(len(arm.joints)))
    lines.append(
      f"| {name} | {arm.athlete.label} | {duration * 1e3:g} | {float(traj.ball_vel[-1, 0]):.3f} | "
      f"{ref.ball_vel[0]:.3f} | {float(np.max(ref_peak - t_max)):+.2f} | {over_all:.2f} | {past:.3f} | "
      f"{varus_peaks[0]:.2f} / {varus_peaks[1]:.2f} | {misses[0]:.3f} / {misses[1]:.3f} |"
    )
    details += [
      "",
      f"## {name}: v_x {float(traj.ball_vel[-1, 0]):.3f} m/s (reference {ref.ball_vel[0]:.3f})",
      "",
      f"Athlete: {arm.athlete.label}; {duration * 1e3:g} ms.",
      "",
      "| joint | T_max (N m) | peak (N m) | reference peak (N m) | over for (ms) | from (ms) "
      "| ROM (deg) | min / max (deg) | reference min / max (deg) |",
      "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for j, joint in enumerate(arm.joints):
      limit = t_max[j]
      over, start = _over(ref.time, ref.mtg_peak[:, j], limit)
      lo, hi = paper.ROM_DEG[j]
      details.append(
        f"| {joint} | {limit:g} | {peak[j]:.2f} | {ref_peak[j]:.2f} | {over:.2f} | "
        f"{'' if start is None else f'{start:.2f}'} | {lo:g} .. {hi:g} | {q[:, j].min():.2f} / {q[:, j].max():.2f} | "
        f"{q_ref[:, j].min():.2f} / {q_ref[:, j].max():.2f} |"
      )
    rotation = arm.joints.index("shoulder_rotation")
    peak_er = np.argmax(ref.q[:, rotation])
    t = timings.split(x)
    used = {m: 1e3 * (b - a) for m, a, b in zip(arm.mtgs, t.t_on, t.t_off, strict=True)}
    details += [
      "",
      f"The shoulder's external rotation peaks ({q_ref[peak_er, rotation]:.1f} deg) at {1e3 * ref.time[peak_er]:.2f} "
      f"ms; IR is on from "
      f"{1e3 * t.t_on[arm.mtgs.index('IR')]:.2f} ms. MTGs on for (ms): "
      + ", ".join(f"{m} {d:.1f}" for m, d in used.items())
      + ".",
    ]
  results.write_table(args.out, lines + details)


if __name__ == "__main__":
  main()
