"""Saving results with what is needed to reproduce them; every file written atomically."""

import dataclasses
import importlib.metadata
import io
import json
import os
import pathlib
import platform
import tempfile
import time

import jax
import numpy as np

from pitchjax import athlete as athlete_lib
from pitchjax import devices, flight, literature, loads, objective, paper, sim, solve
from pitchjax import model as model_lib
from pitchjax import timings as timings_lib

_PACKAGES = ("pitchjax", "jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy", "optax")


def write_atomic(path, data: bytes | str):
  """Writes ``data`` to ``path`` through a temporary file in the same folder and a rename.

  An interrupted write leaves the old file (or none), never half of the new one.
  """
  path = pathlib.Path(path)
  fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
  try:
    with os.fdopen(fd, "wb") as f:
      f.write(data.encode() if isinstance(data, str) else data)
    os.replace(tmp, path)
  except BaseException:
    os.unlink(tmp)
    raise


def check_writable(folder, what: str):
  """Raises ``ValueError`` naming ``what`` unless a file can be created in ``folder`` (made if missing).

  Called before any work starts, so that a long run cannot end unable to save.
  """
  try:
    os.makedirs(folder, exist_ok=True)
    fd, probe = tempfile.mkstemp(dir=folder, prefix=".pitchjax-probe-")
    os.close(fd)
    os.unlink(probe)
  except OSError as e:
    raise ValueError(f"cannot write {what} in {folder}: {e.strerror or e}") from None


def write_json(path, doc: dict):
  write_atomic(path, json.dumps(doc, indent=2) + "\n")


def write_table(path, lines: list[str]):
  """Prints a benchmark's markdown (one string per line) and writes it to ``path``, making its folder."""
  text = "\n".join(lines) + "\n"
  print(text)
  path = pathlib.Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  write_atomic(path, text)


def best_of(fn, repeats: int) -> float:
  """The shortest wall time (s) of ``repeats`` calls of ``fn()``: a timing with the machine's noise least in it."""
  return best_interleaved([fn], repeats)[0]


def best_interleaved(fns, repeats: int) -> list[float]:
  """The shortest wall time (s) of each of ``fns``, called in turn ``repeats`` times, so that the machine's drift
  hits all alike: what a ratio between them should be measured by."""
  best = [np.inf] * len(fns)
  for _ in range(repeats):
    for i, fn in enumerate(fns):
      t0 = time.perf_counter()
      fn()
      best[i] = min(best[i], time.perf_counter() - t0)
  return best


def environment() -> dict:
  """Library versions, Python, the device that ran the computation, and the XLA flags (None: XLA's defaults)."""
  versions = {}
  for name in _PACKAGES:
    try:
      versions[name] = importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
      versions[name] = None
  device = jax.devices()[0]
  return {
    "versions": versions,
    "python": platform.python_version(),
    "device": {"platform": device.platform, "kind": device.device_kind, "count": jax.device_count()},
    "machine": platform.machine(),
    "xla_flags": os.environ.get("XLA_FLAGS"),
  }


def header(env: dict | None = None) -> str:
  """The line a benchmark's table starts with: the device, the CPU cores, the library versions, XLA's flags."""
  env = env or environment()
  d, v = env["device"], env["versions"]
  return (
    f"Device: {d['kind']} ({d['platform']}) x {d['count']}, {devices.available_cores()} CPU cores; "
    f"jax {v['jax']}, mujoco {v['mujoco']}, mujoco-mjx {v['mujoco-mjx']}, optax {v['optax']}, "
    f"Python {env['python']}; XLA_FLAGS: {env['xla_flags'] or 'none'}."
  )


def release_report(traj: sim.Trajectory, timings: timings_lib.Timings, model: model_lib.Model) -> dict:
  """Ball velocity, speed and the angles at release (``Definition.release_angles``: the joints', then the upper
  body's trunk tilts), and the timings, for one unbatched trajectory of ``model``."""
  v = np.asarray(traj.ball_vel[-1], dtype=float)
  speed = float(np.linalg.norm(v))
  definition = model.definition
  angles = np.asarray(sim.release_angles_deg(model, np.asarray(traj.q[-1])), dtype=float)
  return {
    "ball_velocity": v.tolist(),
    "ball_speed": speed,
    "ball_speed_mph": speed / flight.MPH,
    "model": definition.name,
    "release_angles_deg": dict(zip(definition.release_angles, angles.tolist(), strict=True)),
    "duration": float(traj.time[-1]),
    "diverged_at": objective.diverged_at(traj),
    "timings": timings.to_dict(),
  }


def load_report(traj: sim.Trajectory) -> dict:
  """Per joint-load component of an unbatched trajectory with its loads: its peak, when, and its value at release.

  The peak is the largest magnitude among the integrator's evaluations (what a
  load limit bounds), signed as the step's mean is; its time is that step's
  midpoint (s); the value at release is the last step's mean.
  """
  time = np.asarray(traj.time, dtype=float)
  mid = 0.5 * (time[:-1] + time[1:])
  mean, peak = np.asarray(traj.loads, dtype=float), np.asarray(traj.load_peak, dtype=float)
  out = {}
  for i, name in enumerate(loads.NAMES):
    k = int(np.argmax(peak[:, i]))
    out[name] = {
      "unit": loads.COMPONENTS[name].unit,
      "peak": float(np.copysign(peak[k, i], mean[k, i])),
      "time": float(mid[k]),
      "release": float(mean[-1, i]),
    }
  return out


def loads_table(report: dict, source: str) -> str:
  """A ``load_report`` as text, with the published values of each component beside it (``pitchjax.literature``)."""
  lines = [
    f"Joint loads (peak magnitude, signed; + is the named direction), timings: {source}",
    f"  {'component':32}{'peak':>9}{'at ms':>8}{'release':>9}  unit  published (literature.py)",
  ]
  for name, row in report.items():
    published = "; ".join(f"{m.value:g} ({m.source.split(',')[0]}, {m.phase})" for m in literature.for_component(name))
    lines.append(
      f"  {name:32}{row['peak']:9.1f}{1e3 * row['time']:8.1f}{row['release']:9.1f}  {row['unit']:4}  {published}"
    )
  return "\n".join(lines)


def flight_report(model: model_lib.Model, traj: sim.Trajectory) -> dict:
  """The flight of one unbatched trajectory's ball to the plate, with the hand's spin (``flight.report``)."""
  return flight.report(flight.pitch(model, traj))


def flight_table(report: dict, source: str) -> str:
  """A ``flight_report`` as text: SI beside Statcast's fields."""
  r = report
  if r["strike"]:
    verdict = "a strike"
  else:
    verdict = f"not a strike: {100 * r['zone_miss_m']:.3g} cm outside the zone"
  if not r["reaches_plate"]:
    verdict = "does not reach the plate (thrown away from the batter)"
  elif not r["in_the_air"]:
    verdict += "; it meets the ground before the plate (crossing below shown as if it did not)"
  axis = "-" if r["spin_axis"] is None else f"{r['spin_axis']:.0f} deg"
  rows = [
    ("release speed", f"{r['release_speed_m_s']:.2f} m/s", f"release_speed {r['release_speed']:.1f} mph"),
    ("spin", f"{r['release_spin_rate']:.0f} rpm, axis {axis}", "release_spin_rate, spin_axis"),
    (
      "release point",
      f"height {r['release_height_m']:.2f} m, extension {r['extension_m']:.2f} m",
      f"release_pos_z {r['release_pos_z']:.2f} ft, release_pos_x {r['release_pos_x']:.2f} ft, "
      f"release_extension {r['release_extension']:.2f} ft",
    ),
    (
      "at the plate",
      f"height {r['plate_height_m']:.2f} m, lateral {r['plate_lateral_m']:+.2f} m, "
      f"{r['plate_speed_m_s']:.1f} m/s after {r['time_to_plate_s']:.3f} s",
      f"plate_z {r['plate_z']:.2f} ft, plate_x {r['plate_x']:.2f} ft",
    ),
    (
      "break (spin)",
      f"vertical {r['break_vertical_m']:+.3f} m, lateral {r['break_lateral_m']:+.3f} m",
      f"pfx_z {r['pfx_z']:.1f} in, pfx_x {r['pfx_x']:.1f} in",
    ),
  ]
  lines = [f"Flight to the plate (spin: the hand's at release), timings: {source}: {verdict}"]
  lines += [f"  {name:15}{si:50}{statcast}" for name, si, statcast in rows]
  return "\n".join(lines)


def result_document(result: solve.Result, model: model_lib.Model) -> dict:
  """The JSON form of an optimization result of ``model``, with its flight, configuration and environment."""
  ev = result.evaluation
  return {
    **release_report(result.trajectory, result.timings, model),
    "flight": flight_report(model, result.trajectory),
    "cost": float(ev.cost),
    "feasible": bool(objective.feasible_within_tolerance(ev)),
    "feasible_tolerance": objective.REPORT_TOLERANCE,
    "constraints": {
      "rom_violation_deg": np.asarray(ev.rom, dtype=float).tolist(),
      "torque_violation_nm": np.asarray(ev.torque, dtype=float).tolist(),
      "timing_violation_ms": np.asarray(ev.timing, dtype=float).tolist(),
      "load_violation": dict(zip(loads.NAMES, np.asarray(ev.load, dtype=float).tolist(), strict=True)),
      "aim_violation_cm": float(np.asarray(ev.aim, dtype=float)[0]),
      "release_violation_deg": dict(
        zip(model.definition.release_angles, np.asarray(ev.release, dtype=float).tolist(), strict=True)
      ),
      "active": active_constraints(result, model),
    },
    "joint_loads": load_report(result.trajectory),
    "interrupted": result.interrupted,
    "budget_spent": result.budget_spent,
    "n_rollouts": result.n_rollouts,
    "n_gradients": result.n_gradients,
    "wall_time": result.wall_time,
    "stages": result.stages,
    "history": [
      {"stage": s, "iteration": i, "best_cost": c, "rollouts": n, "wall_time": t, "gradients": g}
      for s, i, c, n, t, g in result.history
    ],
    "config": dataclasses.asdict(result.config),
    "dynamics": result.dynamics,
    "athlete": model.athlete.to_dict(),
    "environment": environment(),
  }


# A constraint is active at an optimum within these of its limit (deg; N m or N).
ACTIVE_MARGIN_DEG = 0.5
ACTIVE_MARGIN_NM = 1.0


def active_constraints(
  result: solve.Result, model: model_lib.Model, margin_deg=ACTIVE_MARGIN_DEG, margin_nm=ACTIVE_MARGIN_NM
):
  """The names of the constraints within a margin of binding at the optimum of ``model``: ROM limits, joint torque
  limits, load limits, release bands, bounds."""
  out, traj = [], result.trajectory
  q = np.rad2deg(np.asarray(traj.q, dtype=float))
  for j, name in enumerate(model.joints):
    lo, hi = model.rom_deg[j]
    if q[:, j].min() - lo < margin_deg:
      out.append(f"ROM {name} >= {lo} deg")
    if hi - q[:, j].max() < margin_deg:
      out.append(f"ROM {name} <= {hi} deg")
  peak = np.asarray(traj.mtg_peak, dtype=float).max(axis=0)
  t_max = np.asarray(model_lib.joint_t_max(model.params), dtype=float)
  for j, name in enumerate(model.joints):
    if t_max[j] - peak[j] < margin_nm:
      out.append(f"|torque {name}| <= {t_max[j]:g} N m")
  load_peak = np.asarray(traj.load_peak, dtype=float).max(axis=0)
  for name, limit in (result.config.load_limits or {}).items():
    if limit - load_peak[loads.NAMES.index(name)] < margin_nm:
      out.append(f"|{name}| <= {limit:g} {loads.COMPONENTS[name].unit}")
  bands = objective.check_release_limits(result.config.release_limits)
  if bands:
    at_release = np.asarray(sim.release_angles_deg(model, np.asarray(traj.q[-1])), dtype=float)
  for name, (lo, hi) in bands.items():
    angle = at_release[model.definition.release_angles.index(name)]
    if angle - lo < margin_deg:
      out.append(f"{name} at release >= {lo:g} deg")
    if hi - angle < margin_deg:
      out.append(f"{name} at release <= {hi:g} deg")
  duration = float(traj.time[-1])
  for kind, times in result.timings._asdict().items():
    for mtg, t in zip(model.mtgs, np.asarray(times, dtype=float), strict=True):
      if t <= 1e-6 or t >= duration - 1e-6:
        out.append(f"{kind} {mtg} at bound {t:g} s")
  return out


def trajectory_npz(traj: sim.Trajectory) -> bytes:
  """A trajectory as the bytes of an ``.npz`` file, one array per field (and the load components' names)."""
  buf = io.BytesIO()
  arrays = {k: np.asarray(v) for k, v in traj._asdict().items() if v is not None}
  np.savez(buf, **arrays, load_names=np.array(loads.NAMES))
  return buf.getvalue()


def simulation_config(path) -> dict:
  """The simulation settings (``duration``, ``dt``, ``integrator``) a saved result was made with; {} for bare timings.

  The file is one that ``pitchjax.timings.load`` has already read.
  """
  config = json.loads(pathlib.Path(path).read_text()).get("config") or {}
  return {k: config[k] for k in ("duration", "dt", "integrator") if k in config}


def saved_model(path) -> str | None:
  """The model a saved result (or checkpoint) was made with (``model.MODELS``' name); None for bare timings, and the
  paper's for a result from before the upper body."""
  doc = json.loads(pathlib.Path(path).read_text())
  if not isinstance(doc, dict) or not ({"config", "model"} & doc.keys()):
    return None
  return doc.get("model", model_lib.PAPER.name)


def saved_athlete(path) -> athlete_lib.Athlete | None:
  """The athlete a saved result (or checkpoint) was made for; None for bare timings or a result from before athletes.

  Raises:
    ValueError: a recorded athlete that is not valid.
  """
  doc = json.loads(pathlib.Path(path).read_text())
  return athlete_lib.from_dict(doc["athlete"]) if isinstance(doc, dict) and "athlete" in doc else None


def release_table(report: dict, source: str) -> str:
  """The ball velocity and the joint angles at release of a ``release_report``, for the paper's model beside the
  paper's (section IV, Table V)."""
  v, speed = report["ball_velocity"], report["ball_speed"]
  paper_model = report.get("model", model_lib.PAPER.name) == model_lib.PAPER.name
  definition = model_lib.MODELS[report.get("model", model_lib.PAPER.name)]
  lines = [
    f"Ball velocity at release (t = {report['duration']:.3f} s), timings: {source}",
    f"  {'':8}{'x':>9}{'y':>9}{'z':>9}{'speed':>9}",
    f"  {'m/s':8}" + "".join(f"{c:9.2f}" for c in (*v, speed)),
    f"  {'mph':8}" + "".join(f"{c / flight.MPH:9.2f}" for c in (*v, speed)),
  ]
  if report.get("diverged_at") is not None:
    lines.append(
      f"  DIVERGED at t = {1e3 * report['diverged_at']:.2f} ms (a joint past {objective.MAX_JOINT_SPEED:.0f} rad/s, "
      "the ball past 1000 m/s, or not finite): nothing after it is physical; a singular pose? (docs/upper-body.md 1.3)"
    )
  if paper_model:
    lines.append(
      f"  {'paper':8}" + "".join(f"{c:9.2f}" for c in (*paper.BALL_VELOCITY, paper.BALL_SPEED)) + "  m/s (sec. IV)"
    )
  lines += ["", f"Joint angles at release (deg; + is {', '.join(definition.positive)})"]
  if paper_model:
    lines.append(f"  {'joint':22}{'this model':>12}{'paper sim':>12}{'literature':>12}   (Table V)")
    for name, sim_deg, lit_deg in zip(
      definition.joints, paper.TABLE_V_SIMULATION_DEG, paper.TABLE_V_LITERATURE_DEG, strict=True
    ):
      lines.append(f"  {name:22}{report['release_angles_deg'][name]:12.1f}{sim_deg:12.1f}{lit_deg:12.1f}")
  else:
    lines.append(f"  {'joint':22}{'this model':>12}")
    lines += [f"  {name:22}{report['release_angles_deg'][name]:12.1f}" for name in definition.joints]
    tilts = [name for name in model_lib.TRUNK_TILTS if name in report["release_angles_deg"]]
    if tilts:
      lines += ["", "Trunk tilt against the vertical at release (deg; + toward the plate, + toward the glove side)"]
      lines += [f"  {name:22}{report['release_angles_deg'][name]:12.1f}" for name in tilts]
  return "\n".join(lines)


def table_iv(t: timings_lib.Timings, definition: model_lib.Definition = model_lib.PAPER) -> str:
  """Timings (ms) laid out as the paper's Table IV, for the paper's model the paper's below each row."""
  paper_model = definition is model_lib.PAPER
  lines = [
    "Optimized timings (ms), laid out as the paper's Table IV",
    f"  {'':12}" + "".join(f"{name:>{max(8, len(name) + 1)}}" for name in definition.mtgs),
  ]
  widths = [max(8, len(name) + 1) for name in definition.mtgs]
  for label, ours, theirs in (
    ("t_on", t.t_on, paper.TABLE_IV_T_ON_MS),
    ("t_off", t.t_off, paper.TABLE_IV_T_OFF_MS),
  ):
    lines.append(f"  {label:12}" + "".join(f"{1e3 * v:{w}.1f}" for v, w in zip(ours, widths, strict=True)))
    if paper_model:
      lines.append(f"  {'  paper':12}" + "".join(f"{v:{w}.1f}" for v, w in zip(theirs, widths, strict=True)))
  on_for = [1e3 * (b - a) for a, b in zip(t.t_on, t.t_off, strict=True)]
  lines.append(f"  {'on for':12}" + "".join(f"{v:{w}.1f}" for v, w in zip(on_for, widths, strict=True)))
  return "\n".join(lines)
