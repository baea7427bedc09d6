"""Figures of a pitch (matplotlib): joint angles, the paper's normalized angles, the activation chart,
the net MTG torque at each joint against its limit, the elbow's varus moment and the shoulder's
proximal force, ball velocity, optimizer convergence and the sensitivity of the ball to each timing.

Every function takes one unbatched result (a ``Trajectory``, ``Timings``, an
optimization history or a ``Sensitivity``) and returns a ``matplotlib`` Figure;
``save_all`` writes the set for an optimization result.  Angles are in degrees
and times in milliseconds on the axes.
"""

import pathlib

import matplotlib.pyplot as plt
import numpy as np

from pitchjax import flight as flight_lib
from pitchjax import literature, loads, objective, paper, sim, sweeps
from pitchjax import model as model_lib
from pitchjax import sensitivity as sensitivity_lib
from pitchjax import timings as timings_lib

# What ``save_all`` writes, by file name (without .png).
FIGURES = (
  "joint_angles",
  "normalized_angles",
  "activation",
  "net_torques",
  "joint_loads",
  "ball_velocity",
  "flight",
  "convergence",
  "sensitivity",
)
# Every figure of a rollout takes the model it is of (``definition``: its joints, their positive directions, ROM and
# MTGs; the MTGs listed proximal first, so that the kinetic chain reads downward); the paper's arm by default.


def _time_label(definition: model_lib.Definition) -> str:
  return f"time since {definition.start} (ms)"


def _per_joint(title, draw, definition: model_lib.Definition):
  """A figure of a panel per joint over the pitch's time, ``draw(ax, j)`` filling panel j."""
  n = len(definition.joints)
  fig, axes = plt.subplots(n, 1, figsize=(7, max(9, 1.4 * n)), sharex=True, constrained_layout=True)
  for j, ax in enumerate(axes):
    draw(ax, j)
    ax.grid(alpha=0.3)
  axes[0].legend(loc="upper right", fontsize="small")
  axes[-1].set_xlabel(_time_label(definition))
  fig.suptitle(title)
  return fig


def _joint_label(definition: model_lib.Definition, j: int) -> str:
  return definition.joints[j].replace("_", " ")


def joint_angles(traj: sim.Trajectory, title="Joint angles", definition: model_lib.Definition = model_lib.PAPER):
  """A panel per degree of freedom: the angle over time, the range of motion (the paper's: III.A) shaded outside."""
  t, q = _ms(traj.time), np.rad2deg(np.asarray(traj.q, dtype=float))

  def draw(ax, j):
    lo, hi = definition.rom_deg[j]
    span = max(hi - lo, np.ptp(q[:, j]))
    ax.axhspan(lo - span, lo, color="tab:red", alpha=0.12, lw=0)
    ax.axhspan(hi, hi + span, color="tab:red", alpha=0.12, lw=0, label="outside range of motion" if j == 0 else None)
    ax.plot(t, q[:, j], color="k")
    pad = 0.1 * (max(hi, q[:, j].max()) - min(lo, q[:, j].min()))
    ax.set_ylim(min(lo, q[:, j].min()) - pad, max(hi, q[:, j].max()) + pad)
    ax.set_ylabel(f"{_joint_label(definition, j)}\n(deg, + {definition.positive[j]})")

  return _per_joint(title, draw, definition)


def normalized_angles(traj: sim.Trajectory, definition: model_lib.Definition = model_lib.PAPER):
  """Shoulder rotation and elbow, angle and time as percentages of their maxima: the layout of the paper's Figs. 4-5.

  As the paper says (section IV), "both the time and angles were normalized as
  percentages of the maximum values": ``100 q / max |q|`` against
  ``100 t / t_final``.
  """
  t = 100 * np.asarray(traj.time, dtype=float) / float(traj.time[-1])
  q = np.asarray(traj.q, dtype=float)
  fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
  for ax, joint, label in (
    (axes[0], "shoulder_rotation", "shoulder ER (+) / IR (-), Fig. 4"),
    (axes[1], "elbow", "elbow flexion (+) / extension (-), Fig. 5"),
  ):
    angle = q[:, definition.joints.index(joint)]
    ax.plot(t, 100 * angle / np.abs(angle).max(), color="k", label="this model")
    ax.axhline(0, color="0.6", lw=0.8)
    ax.set_xlabel(f"time (% of the simulated phase, from {definition.start})")
    ax.set_ylabel("angle (% of its maximum magnitude)")
    ax.set_title(label)
    ax.grid(alpha=0.3)
    ax.legend()
  return fig


def activation_chart(
  timings: timings_lib.Timings,
  duration=None,
  reference=None,
  reference_label="reference",
  definition: model_lib.Definition = model_lib.PAPER,
):
  """A bar per MTG from t_on to t_off, proximal at the top, over ``duration`` (s; None: the model's); ``reference``
  (Timings) is drawn hatched beside it."""
  duration = definition.duration if duration is None else duration
  mtgs = definition.mtgs
  fig, ax = plt.subplots(figsize=(8, max(4, 0.3 * len(mtgs))), constrained_layout=True)
  rows = np.arange(len(mtgs))
  for timings_, offset, style, label in (
    (timings, -0.18 if reference is not None else 0.0, {"color": "tab:blue"}, "this run"),
    (reference, 0.18, {"facecolor": "none", "edgecolor": "tab:gray", "hatch": "//"}, reference_label),
  ):
    if timings_ is None:
      continue
    on, off = 1e3 * np.asarray(timings_.t_on, dtype=float), 1e3 * np.asarray(timings_.t_off, dtype=float)
    height = 0.34 if reference is not None else 0.6
    ax.barh(rows + offset, off - on, left=on, height=height, label=label, **style)
    for r, a, b in zip(rows + offset, on, off, strict=True):
      if b - a <= 1e-6:  # off for the whole phase: say so, since a bar of zero length shows nothing
        ax.text(a + 0.5, r, "off", va="center", fontsize="small", color=style.get("color", "tab:gray"))
  ax.set_yticks(rows, mtgs)
  ax.invert_yaxis()
  ax.set_xlim(0, 1e3 * duration)
  ax.set_xlabel(_time_label(definition))
  ax.set_ylabel("muscle torque generator (proximal at the top)")
  ax.set_title("Activation: each MTG from t_on to t_off")
  ax.grid(axis="x", alpha=0.3)
  if reference is not None:
    ax.legend(loc="lower right")
  return fig


def net_torques(
  traj: sim.Trajectory,
  title="Net MTG torque at each joint",
  t_max=None,
  definition: model_lib.Definition = model_lib.PAPER,
):
  """A panel per joint: each step's peak |net MTG torque| (the torque limits' reading) under the joint's T_max.

  ``t_max``: (nj,) the limits drawn (N m), an athlete's (``pitchjax.model.joint_t_max``); None for the model's
  reference athlete's.

  The peak is over every point the integrator evaluates the torque
  (``Trajectory.mtg_peak``), drawn as a step over each step's span, so that
  the spike of an onset against the joint's motion shows at full height.
  """
  t, peak = _ms(traj.time), np.asarray(traj.mtg_peak, dtype=float)
  t_max = np.asarray(model_lib.joint_t_max(definition) if t_max is None else t_max, dtype=float)

  def draw(ax, j):
    limit = float(t_max[j])
    ax.stairs(peak[:, j], t, color="k", baseline=None, label="peak in each step")
    ax.axhline(limit, color="tab:red", ls="--", label="T_max (the limit, paper III.A)")
    ax.set_ylim(0, 1.1 * max(limit, peak[:, j].max()))
    ax.set_ylabel(f"{_joint_label(definition, j)}\n(N m)")

  return _per_joint(title, draw, definition)


# The components drawn by ``joint_loads``: the ones injury is read from (``pitchjax.literature``).
_DRAWN_LOADS = ("elbow_varus", "shoulder_proximal_force")


def joint_loads(traj: sim.Trajectory, title="Joint loads", definition: model_lib.Definition = model_lib.PAPER):
  """The elbow's varus moment and the shoulder's proximal force over the pitch, the published peaks marked.

  Each step's mean (``Trajectory.loads``) as a line at the step's midpoint,
  and each step's peak magnitude (what a load limit reads) as a step; the
  published values (``pitchjax.literature``) as dotted lines.
  """
  time = _ms(traj.time)
  mid = 0.5 * (time[:-1] + time[1:])
  mean, peak = np.asarray(traj.loads, dtype=float), np.asarray(traj.load_peak, dtype=float)
  fig, axes = plt.subplots(len(_DRAWN_LOADS), 1, figsize=(7, 6), sharex=True, constrained_layout=True)
  for ax, name in zip(axes, _DRAWN_LOADS, strict=True):
    i = loads.NAMES.index(name)
    ax.plot(mid, mean[:, i], color="k", label="each step's mean")
    ax.stairs(peak[:, i], time, color="0.6", baseline=None, label="peak magnitude in each step")
    for m, style in zip(literature.for_component(name), (":", "-."), strict=False):
      ax.axhline(m.value, color="tab:blue", ls=style, label=f"{m.source.split(',')[0]}: {m.value:g}")
    ax.axhline(0, color="0.8", lw=0.8)
    ax.set_ylabel(f"{name.replace('_', ' ')}\n({loads.COMPONENTS[name].unit})")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
  axes[-1].set_xlabel(_time_label(definition))
  fig.suptitle(title)
  return fig


def front(front, title=None):
  """The speed-load front: v_x against the limit, the unconstrained optimum and the published values marked.

  ``front`` is a ``pitchjax.studies.Front``; its search failures (a looser
  limit reaching less than a tighter one) are ringed in red.
  """
  pts = [p for p in front.points if np.isfinite(p.limit)]
  free = front.points[-1]
  unit = loads.COMPONENTS[front.component].unit
  fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
  ax.plot([p.limit for p in pts], [p.vx for p in pts], "ko-", label="best v_x under the limit")
  ax.plot([free.peak], [free.vx], "k*", ms=12, label=f"unconstrained optimum (peak {free.peak:.0f} {unit})")
  failed = [p for p in pts if p.limit in front.failures]
  if failed:
    ax.plot(
      [p.limit for p in failed], [p.vx for p in failed], "o", mfc="none", mec="tab:red", ms=14, label="search failure"
    )
  for m, style in zip(literature.for_component(front.component), (":", "-."), strict=False):
    ax.axvline(m.value, color="tab:blue", ls=style, label=f"{m.source.split(',')[0]}: {m.value:g} {unit}")
  ax.set_xlabel(f"limit on |{front.component.replace('_', ' ')}| ({unit})")
  ax.set_ylabel("ball velocity toward the batter (m/s)")
  ax.set_title(title or f"What a limit on {front.component.replace('_', ' ')} costs")
  ax.grid(alpha=0.3)
  ax.legend(fontsize="small")
  return fig


def ball_velocity(traj: sim.Trajectory, definition: model_lib.Definition = model_lib.PAPER):
  """The ball's velocity components and speed over time, the paper's at release marked (for the paper's model)."""
  t, v = _ms(traj.time), np.asarray(traj.ball_vel, dtype=float)
  fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
  for i, name in enumerate(("x (toward the batter)", "y (up)", "z")):
    ax.plot(t, v[:, i], label=f"v_{name}")
  ax.plot(t, np.linalg.norm(v, axis=-1), color="k", label="speed")
  if definition is model_lib.PAPER:
    ax.plot([t[-1]], [paper.BALL_SPEED], "k*", ms=10, label=f"paper's release speed ({paper.BALL_SPEED} m/s)")
  ax.set_xlabel(_time_label(definition))
  ax.set_ylabel("ball velocity (m/s)")
  ax.set_title("Ball velocity")
  ax.grid(alpha=0.3)
  ax.legend(fontsize="small")
  return fig


def convergence(history, cost="neg_vx"):
  """Best feasible v_x against rollouts and wall time, a line per stage, from ``Result.history`` (or its JSON)."""
  rows = [tuple(h.values()) if isinstance(h, dict) else tuple(h) for h in history]
  curves = []
  for stage in dict.fromkeys(r[0] for r in rows):
    _, _, best, n, t = np.array([r[:5] for r in rows if r[0] == stage], dtype=object).T
    curves.append((stage, None, n.astype(float), t.astype(float), objective.forward_velocity(best.astype(float), cost)))
  return best_so_far(curves, "Optimizer convergence (gaps: no feasible point yet)", "stage")


def best_so_far(curves, title, legend_title, rollouts_label="rollouts", time_label="wall time (s)"):
  """Best feasible v_x so far against rollouts (log scale) and wall time.

  Args:
    curves: ``(label, color, rollouts, seconds, v_x)`` per line; a label or
      color of None gets none / the next default color.
    title: the figure's title.
    legend_title: the legend's title.
    rollouts_label, time_label: the axis labels.
  """
  fig, axes = plt.subplots(1, 2, figsize=(10.5, 4), constrained_layout=True)
  for label, color, n, t, vx in curves:
    axes[0].plot(n, vx, color=color, label=label, lw=1.2)
    axes[1].plot(t, vx, color=color, label=label, lw=1.2)
  axes[0].set_xlabel(rollouts_label)
  axes[0].set_xscale("log")
  axes[1].set_xlabel(time_label)
  for ax in axes:
    ax.set_ylabel("best feasible v_x toward the batter (m/s)")
    ax.grid(alpha=0.3)
  axes[0].legend(title=legend_title)
  fig.suptitle(title)
  return fig


def sensitivity(s, title="Sensitivity of the ball to each timing", definition: model_lib.Definition = model_lib.PAPER):
  """d(ball speed)/d(timing) and d(v_x)/d(timing) per MTG, for t_on and t_off (m/s per ms)."""
  n = len(definition.mtgs)
  fig, axes = plt.subplots(1, 2, figsize=(10, max(4, 0.3 * n)), sharey=True, constrained_layout=True)
  rows = np.arange(n)
  for ax, part, label in (
    (axes[0], slice(0, n), "t_on"),
    (axes[1], slice(n, None), "t_off"),
  ):
    ax.barh(rows - 0.2, np.asarray(s.speed)[part], height=0.4, label="ball speed")
    ax.barh(rows + 0.2, np.asarray(s.vx)[part], height=0.4, label="v_x toward the batter")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_title(f"later {label}")
    ax.set_xlabel("change of the ball (m/s per ms later)")
    ax.grid(axis="x", alpha=0.3)
  axes[0].set_yticks(rows, definition.mtgs)
  axes[0].invert_yaxis()
  axes[1].legend(fontsize="small")
  fig.suptitle(title)
  return fig


def tornado(s, top: int = 15, title="What each model parameter is worth: d v_x per 1 % change"):
  """The ``top`` parameters of a ``sensitivity.ParameterSensitivity`` by magnitude, both readings side by side
  (fixed timings; re-optimized, the envelope theorem's), largest on top (m/s per 1 %)."""
  order = sensitivity_lib.ranked(s)[:top]
  rows = np.arange(len(order))
  fig, ax = plt.subplots(figsize=(8, 0.32 * len(order) + 1.5), constrained_layout=True)
  ax.barh(rows - 0.2, np.asarray(s.fixed)[order], height=0.4, label="fixed timings")
  if s.optimum is not None:
    ax.barh(rows + 0.2, np.asarray(s.optimum)[order], height=0.4, label="timings re-optimized (envelope)")
  ax.axvline(0, color="k", lw=0.8)
  ax.set_yticks(rows, [s.names[i] for i in order])
  ax.invert_yaxis()
  ax.set_xlabel("change of v_x (m/s) for +1 % of the parameter")
  ax.grid(axis="x", alpha=0.3)
  ax.legend(fontsize="small", loc="lower right")
  ax.set_title(title)
  return fig


def sweep(rows, x: str, panels, title: str, x_label: str, marks=()):
  """A sweep's results (``pitchjax.sweeps.read_table``'s rows) against one of its columns, a panel per group.

  Args:
    rows: the sweep's rows.
    x: the column on the horizontal axis.
    panels: per panel, ``(y label, columns)``: the columns drawn in it.
    title: the figure's title.
    x_label: the horizontal axis's label.
    marks: ``(x value, label)`` pairs drawn as vertical lines (the paper's choice, say).
  """

  order = np.argsort(sweeps.column(rows, x))
  xs = sweeps.column(rows, x)[order]
  fig, axes = plt.subplots(len(panels), 1, figsize=(7, 2.6 * len(panels)), sharex=True, constrained_layout=True)
  for ax, (label, columns) in zip(np.atleast_1d(axes), panels, strict=True):
    for c in columns:
      ax.plot(xs, sweeps.column(rows, c)[order], "o-", ms=3, label=c.replace("release_", "").replace("_deg", ""))
    for value, text in marks:
      ax.axvline(value, color="k", ls=":", lw=1)
      ax.annotate(text, (value, 1), xycoords=("data", "axes fraction"), fontsize="small", va="top")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
    if len(columns) > 1:
      ax.legend(fontsize="small")
  np.atleast_1d(axes)[-1].set_xlabel(x_label)
  fig.suptitle(title)
  return fig


def flight(p: flight_lib.Pitch, title=None):
  """The ball's flight to the plate of one pitch (``flight.pitch`` of one rollout): from behind the catcher, with
  the zone and the plate, and from the side, each beside the spinless flight."""
  f = p.field
  fig, (back, side) = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True, width_ratios=(1, 2))
  for fl, style, label in ((p.flight, "-", "the pitch"), (p.spinless, ":", "without spin")):
    pos = np.asarray(fl.pos, dtype=float)
    height = pos[:, 1] + f.mound
    back.plot(-pos[:, 2], height, "k" + style, label=label)  # the catcher's right is -z
    side.plot(pos[:, 0] + f.stride, height, "k" + style, label=label)
  cross = np.asarray(p.flight.pos[-1], dtype=float)
  back.add_patch(plt.Circle((-cross[2], cross[1] + f.mound), p.radius, color="tab:red", zorder=3))
  bottom, top = f.zone
  half = f.plate_width / 2
  back.add_patch(plt.Rectangle((-half, bottom), 2 * half, top - bottom, fill=False, ec="tab:blue", label="zone"))
  back.plot([-half, half], [0, 0], color="0.3", lw=4, label="plate")
  back.axhline(0, color="0.6", lw=0.8)
  back.set_aspect("equal")
  back.set_xlabel("to the catcher's right (m; Statcast plate_x)")
  back.set_ylabel("height above the plate's ground (m)")
  back.set_title("from behind the catcher")
  side.plot([f.rubber_to_plate] * 2, [bottom, top], color="tab:blue", lw=4, label="zone at the plate")
  side.axhline(0, color="0.6", lw=0.8)
  side.set_xlabel("distance from the rubber (m)")
  side.set_ylabel("height (m)")
  side.set_title("from the side")
  for ax in (back, side):
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
  miss = float(p.zone_miss)
  verdict = "a strike" if flight_lib.is_strike(p.flight.reaches, miss) else f"{miss:.2f} m outside the zone"
  fig.suptitle(title or f"The flight to the plate: {verdict}")
  return fig


def save_all(
  folder,
  traj: sim.Trajectory,
  timings: timings_lib.Timings,
  history=None,
  sens=None,
  cost="neg_vx",
  pitch: flight_lib.Pitch | None = None,
  t_max=None,
  definition: model_lib.Definition = model_lib.PAPER,
):
  """Writes the ``FIGURES`` that apply as PNGs and returns their paths.

  Convergence needs ``history`` (``Result.history`` or its JSON), sensitivity ``sens``,
  the joint loads a trajectory that has them (``simulate(..., loads=True)``), the
  flight ``pitch`` (``flight.pitch`` of ``traj``); ``t_max``: the torque limits
  (``net_torques``); ``definition``: the model (the paper's: Table IV beside the activations).
  """
  folder = pathlib.Path(folder)
  paper_model = definition is model_lib.PAPER
  figures = {
    "joint_angles": joint_angles(traj, definition=definition),
    "normalized_angles": normalized_angles(traj, definition=definition),
    "activation": activation_chart(
      timings,
      float(traj.time[-1]),
      reference=timings_lib.paper_timings() if paper_model else None,
      reference_label="paper, Table IV",
      definition=definition,
    ),
    "net_torques": net_torques(traj, t_max=t_max, definition=definition),
  }
  if traj.loads is not None:
    figures["joint_loads"] = joint_loads(traj, definition=definition)
  figures["ball_velocity"] = ball_velocity(traj, definition=definition)
  if pitch is not None:
    figures["flight"] = flight(pitch)
  if history:
    figures["convergence"] = convergence(history, cost)
  if sens is not None:
    figures["sensitivity"] = sensitivity(sens, definition=definition)
  paths = []
  for name, fig in figures.items():
    paths.append(folder / f"{name}.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
  return paths


def _ms(time):
  return 1e3 * np.asarray(time, dtype=float)
