"""The linearization of the objective (``Problem.linearize``): its accuracy and its price in rollouts.

* Accuracy (float64): the exact law's derivatives of v_x and of every
  constraint function against central differences (h = 1e-6 s) at random
  timings, and at Table IV's timings, where times meet (E_FLX's t_on = t_off =
  0, H_FLX's t_off at the end): there against one-sided differences (h = 1e-7 s)
  of the side the time grid's order keeps (``sim.time_grid``).
* Price (default precision): a batch linearized against the same batch rolled
  out (``Problem.eval``), compiled, best of three, at several batch sizes, and
  each program's compile time: ``solve.Config.gradient_price`` is the ratio at
  64, the gradient stage's batch of 8 starts by 8 step lengths.

    python benchmarks/gradients.py [--out benchmarks/results/gradients.md] [--batches 8,64,256]
"""

import argparse
import time

import jax
import numpy as np

import pitchjax
from pitchjax import objective, paper, results, timings

H, H_SIDE = 1e-6, 1e-7  # s


def _values(lin):
  return np.concatenate([np.asarray(lin.evaluation.ball_velocity)[:, :1], np.asarray(lin.evaluation.constraints)], 1)


def accuracy(points):
  """Rows (point, quantity, relative error of the derivative against finite differences); float64."""
  rows = []
  with jax.enable_x64(True):
    arm = pitchjax.load_model()
    problem = objective.Problem(arm, load_limits={"elbow_varus": 1.0})
    names = ("v_x", *objective.constraint_names(arm))
    for label, x, one_sided in points:
      d = x.size
      steps = (H_SIDE if one_sided else H) * np.eye(d)
      lin = problem.linearize(np.concatenate([x[None], x + steps, x - steps]))
      values = _values(lin)
      got = np.concatenate([np.asarray(lin.d_vx)[:1], np.asarray(lin.d_constraints)[0]])
      with np.errstate(invalid="ignore"):
        central = (values[1 : 1 + d] - values[1 + d :]) / (2 * H)
        above = (values[1 : 1 + d] - values[0]) / H_SIDE
        below = (values[0] - values[1 + d :]) / H_SIDE
      for i, name in enumerate(names):
        if not np.isfinite(values[0, i]) or name.startswith("timing"):
          continue
        if one_sided:  # each timing's side: the one its derivative is (below at the end, above elsewhere here)
          at_end = np.isclose(x, paper.DURATION)
          fd = np.where(at_end, below[:, i], above[:, i])
        else:
          fd = central[:, i]
        scale = np.linalg.norm(fd)
        if scale > 0:
          rows.append((label, name, np.linalg.norm(got[i] - fd) / scale))
  return rows


def price(batches, repeats=3):
  """Rows (batch, rollout ms, linearization ms, ratio, compile s of each)."""
  arm = pitchjax.load_model()
  problem = objective.Problem(arm)
  rows = []
  for b in batches:
    x = timings.random_valid(2, b)
    compiled = []
    for fn in (problem.eval, problem.linearize):
      t0 = time.perf_counter()
      jax.block_until_ready(fn(x))
      compiled.append(time.perf_counter() - t0)
    forward, linear = results.best_interleaved(
      [lambda x=x: jax.block_until_ready(problem.eval(x)), lambda x=x: jax.block_until_ready(problem.linearize(x))],
      repeats,
    )
    rows.append((b, 1e3 * forward, 1e3 * linear, linear / forward, *compiled))
  return rows


def main():
  parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  parser.add_argument("--out", default="benchmarks/results/gradients.md")
  parser.add_argument("--batches", default="8,64,256")
  args = parser.parse_args()
  paper_x = np.asarray(timings.as_array(pitchjax.paper_timings()), float)
  points = [(f"random {k}", x, False) for k, x in enumerate(timings.random_valid(1, 2))]
  points.append(("Table IV (times meet)", paper_x, True))
  acc = accuracy(points)
  cost = price([int(b) for b in args.batches.split(",")])
  lines = [
    "# The linearization: accuracy and price (benchmarks/gradients.py)",
    "",
    results.header(),
    "",
    "## Accuracy (float64): relative error |derivative - finite differences| / |finite differences|",
    "",
    f"Central differences (h = {H:g} s) at random timings; at Table IV's, one-sided (h = {H_SIDE:g} s) on the side "
    "the time grid's order keeps. The worst of each kind of constraint function:",
    "",
    "| point | v_x | ROM extremes | torque peaks | elbow varus peak |",
    "| --- | --- | --- | --- | --- |",
  ]
  for label in dict.fromkeys(r[0] for r in acc):
    worst = {}
    for _, name, e in (r for r in acc if r[0] == label):
      kind = name.split()[0] if name != "load elbow_varus" else "varus"
      worst[kind] = max(worst.get(kind, 0.0), e)
    cells = " | ".join(f"{worst[k]:.1e}" if k in worst else "-" for k in ("v_x", "rom", "torque", "varus"))
    lines.append(f"| {label} | {cells} |")
  lines += [
    "",
    "Where times meet (Table IV) the derivative is one-sided, and wrong for a peak in two cases (docs/model.md): where "
    "a window opens (E_FLX's t_on = t_off, its onset torque jumps into the peak) and where an onset sits exactly on a "
    "point of the regular grid (MAR at 14.5 ms, W_FLX at 29 ms: the peak reads a duplicate evaluation's derivative), "
    "and a ROM extreme's where a timing on a grid point kinks it; the errors of 1 above are those.",
  ]
  lines += [
    "",
    "## Price: a batch linearized against the same batch rolled out (default precision)",
    "",
    "| batch | rollout (ms) | linearization (ms) | ratio | compile s (rollout / linearization) |",
    "| --- | --- | --- | --- | --- |",
  ]
  lines += [f"| {b} | {f:.1f} | {g:.1f} | {r:.1f} | {c1:.1f} / {c2:.1f} |" for b, f, g, r, c1, c2 in cost]
  text = "\n".join(lines) + "\n"
  results.write_atomic(args.out, text.encode())
  print(text)


if __name__ == "__main__":
  main()
