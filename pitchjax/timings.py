"""Timing vectors: the 7 activation and 7 deactivation times of the MTGs.

A timing vector is 14 numbers in seconds, the seven ``t_on`` then the seven
``t_off``, in ``pitchjax.model.MTGS`` order (Table IV's).  In JSON it is
``{"t_on": [...7], "t_off": [...7]}``.  ``t_on == t_off`` means the MTG never acts
(Table IV's E.FLX).
"""

import json
import pathlib
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pitchjax import paper
from pitchjax.model import MTGS

N_MTG = len(MTGS)
SIZE = 2 * N_MTG


class Timings(NamedTuple):
  """A timing pytree; either field may carry leading batch dimensions.

  Attributes:
    t_on: (..., 7) activation times (s).
    t_off: (..., 7) deactivation times (s).
  """

  t_on: jax.Array
  t_off: jax.Array

  def to_dict(self) -> dict:
    """The JSON form, ``{"t_on": [...], "t_off": [...]}`` (one unbatched vector)."""
    return {"t_on": np.asarray(self.t_on).tolist(), "t_off": np.asarray(self.t_off).tolist()}


def as_array(timings) -> jax.Array:
  """A ``Timings`` or an array of shape (..., 14), as an array of shape (..., 14)."""
  if isinstance(timings, Timings):
    return jnp.concatenate(jnp.broadcast_arrays(timings.t_on, timings.t_off), axis=-1)
  return jnp.asarray(timings)


def split(x) -> Timings:
  """An array of shape (..., 14) as ``Timings``."""
  return Timings(x[..., :N_MTG], x[..., N_MTG:])


def paper_timings() -> Timings:
  """Table IV's optimized timings, in seconds."""
  return Timings(np.array(paper.TABLE_IV_T_ON_MS) / 1e3, np.array(paper.TABLE_IV_T_OFF_MS) / 1e3)


def from_pairs(t) -> np.ndarray:
  """Timing vectors (n, 14) from two times per MTG (n, 2, 7): each pair sorted, so that t_on <= t_off."""
  t = np.sort(np.asarray(t), axis=1)
  return t.reshape(len(t), SIZE)


def random_valid(seed: int, n: int, duration: float = paper.DURATION) -> np.ndarray:
  """``n`` random timing vectors (n, 14), each t_on <= t_off, uniform in [0, duration] (s); for tests and benchmarks."""
  return from_pairs(np.random.default_rng(seed).uniform(0, duration, (n, 2, N_MTG)))


def validate(timings) -> np.ndarray:
  """Checks concrete timings and returns them as a float array of shape (..., 14).

  Raises:
    ValueError: naming the first problem: a shape that does not end in 14, a
      non-finite or negative time, or an MTG with ``t_on > t_off``.
  """
  if isinstance(timings, Timings):
    t_on, t_off = np.asarray(timings.t_on, dtype=float), np.asarray(timings.t_off, dtype=float)
    if t_on.shape[-1:] != (N_MTG,) or t_off.shape[-1:] != (N_MTG,):
      raise ValueError(f"t_on and t_off need {N_MTG} times each, got shapes {t_on.shape} and {t_off.shape}")
    x = np.concatenate(np.broadcast_arrays(t_on, t_off), axis=-1)
  else:
    try:
      x = np.asarray(timings, dtype=float)
    except (TypeError, ValueError):
      raise ValueError(f"timings must be numbers, got {timings!r}") from None
  if x.ndim == 0 or x.shape[-1] != SIZE:
    raise ValueError(f"a timing vector has {SIZE} numbers ({N_MTG} t_on then {N_MTG} t_off), got shape {x.shape}")
  if not np.all(np.isfinite(x)):
    raise ValueError("timings must be finite, found NaN or inf")
  if np.any(x < 0):
    raise ValueError(f"timings must be >= 0 s, found {x.min():g}")
  late = x[..., :N_MTG] > x[..., N_MTG:]
  if np.any(late):
    *batch, i = np.argwhere(late)[0]
    on, off = x[(*batch, i)], x[(*batch, N_MTG + i)]
    raise ValueError(f"t_on > t_off for MTG {MTGS[i]} ({on:g} s > {off:g} s)")
  return x


def load(path) -> Timings:
  """Reads timings from JSON: ``{"t_on": [...], "t_off": [...]}``, or a result holding them under ``timings``.

  The values are read as they are: ``pitchjax.simulate`` checks them (unless
  told not to, as for an optimizer's result, which may break t_on <= t_off).

  Raises:
    ValueError: a missing or unreadable file, not JSON, no timings in it, or
      not 7 numbers for each of t_on and t_off.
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
    if not numbers or len(v) != N_MTG:
      raise ValueError(f"{path}: {key} must be a list of {N_MTG} numbers")
  return Timings(np.asarray(doc["t_on"], dtype=float), np.asarray(doc["t_off"], dtype=float))
