"""Timing vectors: the activation and deactivation times of a model's MTGs.

A timing vector is 2 nm numbers in seconds, the nm ``t_on`` then the nm
``t_off``, in the model's MTG order (``Model.mtgs``; the paper's: Table IV's, 7
MTGs, 14 numbers).  In JSON it is ``{"t_on": [...], "t_off": [...]}``.
``t_on == t_off`` means the MTG never acts (Table IV's E.FLX).  Nothing here
knows a model: a vector's MTG count is its length's half, and ``validate`` takes
the MTG names it checks against.
"""

import json
import pathlib
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pitchjax import paper


class Timings(NamedTuple):
  """A timing pytree; either field may carry leading batch dimensions.

  Attributes:
    t_on: (..., nm) activation times (s).
    t_off: (..., nm) deactivation times (s).
  """

  t_on: jax.Array
  t_off: jax.Array

  def to_dict(self) -> dict:
    """The JSON form, ``{"t_on": [...], "t_off": [...]}`` (one unbatched vector)."""
    return {"t_on": np.asarray(self.t_on).tolist(), "t_off": np.asarray(self.t_off).tolist()}


def as_array(timings) -> jax.Array:
  """A ``Timings`` or an array of shape (..., 2 nm), as an array of shape (..., 2 nm)."""
  if isinstance(timings, Timings):
    return jnp.concatenate(jnp.broadcast_arrays(timings.t_on, timings.t_off), axis=-1)
  return jnp.asarray(timings)


def split(x) -> Timings:
  """An array of shape (..., 2 nm) as ``Timings``."""
  n = x.shape[-1] // 2
  return Timings(x[..., :n], x[..., n:])


def paper_timings() -> Timings:
  """Table IV's optimized timings, in seconds."""
  return Timings(np.array(paper.TABLE_IV_T_ON_MS) / 1e3, np.array(paper.TABLE_IV_T_OFF_MS) / 1e3)


def from_pairs(t) -> np.ndarray:
  """Timing vectors (n, 2 nm) from two times per MTG (n, 2, nm): each pair sorted, so that t_on <= t_off."""
  t = np.sort(np.asarray(t), axis=1)
  return t.reshape(len(t), -1)


def random_valid(
  seed: int, n: int, n_mtg: int = len(paper.TABLE_IV_T_ON_MS), duration: float = paper.DURATION
) -> np.ndarray:
  """``n`` random timing vectors (n, 2 n_mtg), each t_on <= t_off, uniform in [0, duration] (s); for tests and
  benchmarks (by default the paper's 7 MTGs and 60 ms)."""
  return from_pairs(np.random.default_rng(seed).uniform(0, duration, (n, 2, n_mtg)))


def validate(timings, mtgs: tuple) -> np.ndarray:
  """Checks concrete timings for a model of MTGs ``mtgs`` and returns them as a float array of shape (..., 2 nm).

  Raises:
    ValueError: naming the first problem: a shape that does not end in 2 nm, a
      non-finite or negative time, or an MTG with ``t_on > t_off``.
  """
  n = len(mtgs)
  if isinstance(timings, Timings):
    t_on, t_off = np.asarray(timings.t_on, dtype=float), np.asarray(timings.t_off, dtype=float)
    if t_on.shape[-1:] != (n,) or t_off.shape[-1:] != (n,):
      raise ValueError(f"t_on and t_off need {n} times each, got shapes {t_on.shape} and {t_off.shape}")
    x = np.concatenate(np.broadcast_arrays(t_on, t_off), axis=-1)
  else:
    try:
      x = np.asarray(timings, dtype=float)
    except (TypeError, ValueError):
      raise ValueError(f"timings must be numbers, got {timings!r}") from None
  if x.ndim == 0 or x.shape[-1] != 2 * n:
    raise ValueError(f"a timing vector has {2 * n} numbers ({n} t_on then {n} t_off), got shape {x.shape}")
  if not np.all(np.isfinite(x)):
    raise ValueError("timings must be finite, found NaN or inf")
  if np.any(x < 0):
    raise ValueError(f"timings must be >= 0 s, found {x.min():g}")
  late = x[..., :n] > x[..., n:]
  if np.any(late):
    *batch, i = np.argwhere(late)[0]
    on, off = x[(*batch, i)], x[(*batch, n + i)]
    raise ValueError(f"t_on > t_off for MTG {mtgs[i]} ({on:g} s > {off:g} s)")
  return x


def load(path) -> Timings:
  """Reads timings from JSON: ``{"t_on": [...], "t_off": [...]}``, or a result holding them under ``timings``.

  The values are read as they are: ``pitchjax.simulate`` checks them (unless
  told not to, as for an optimizer's result, which may break t_on <= t_off).

  Raises:
    ValueError: a missing or unreadable file, not JSON, no timings in it, or
      t_on and t_off not lists of as many numbers (``pitchjax.simulate`` checks
      their count against the model's MTGs).
  """
  path = pathlib.Path(path)
  try:
    doc = json.loads(path.read_text())
  except FileNotFoundError:
    raise ValueError(f"no such file: {path}") from None
  except (OSError, UnicodeDecodeError) as e:
    raise ValueError(f"cannot read {path}: {e}") from None
  except json.JSONDecodeError as e:
    raise ValueError(f"{path} is not JSON: {e}") from None
  if isinstance(doc, dict) and isinstance(doc.get("timings"), dict):
    doc = doc["timings"]
  if not isinstance(doc, dict) or not {"t_on", "t_off"} <= doc.keys():
    raise ValueError(
      f'{path} is not a timing file: expected {{"t_on": [...], "t_off": [...]}} or a result with "timings"'
    )
  for key in ("t_on", "t_off"):
    v = doc[key]
    numbers = isinstance(v, list) and all(isinstance(e, (int, float)) and not isinstance(e, bool) for e in v)
    if not numbers or not v:
      raise ValueError(f"{path}: {key} must be a list of numbers")
  if len(doc["t_on"]) != len(doc["t_off"]):
    raise ValueError(f"{path}: t_on has {len(doc['t_on'])} numbers and t_off {len(doc['t_off'])}: one pair per MTG")
  return Timings(np.asarray(doc["t_on"], dtype=float), np.asarray(doc["t_off"], dtype=float))


def load_points(paths) -> tuple[tuple[float, ...], ...]:
  """The timing vectors of files (``load``'s), as ``solve.Config.start_points`` holds them: one tuple (2 nm,) each.

  Raises:
    ValueError: as ``load``.
  """
  return tuple(tuple(np.asarray(as_array(load(p)), dtype=float).tolist()) for p in paths)
