"""The search's rollout as one Pallas kernel: each block of rollouts runs every step with its state in registers.

``Problem(kernel="pallas")`` evaluates a batch with it instead of XLA's
program (``objective.KERNELS``).  XLA compiles ``sim.rollout``'s scan into a
sequence of fused loops over the batch, launched once per step (and per RK4
stage): on a GPU a small batch's rollout costs those launches, not the
arithmetic (``benchmarks/results/step_profile_gpu_b100.md``).  Here one
program per block of ``BLOCK`` rollouts (``jax.experimental.pallas``, Triton
on a GPU) runs all of them: the state, the extremes and the peaks stay in
registers, the step loop is a ``fori_loop`` inside the kernel, and what leaves
it is the rollout's ``sim.Summary``, all the objective reads.

The step is ``sim.step_function``'s, RK4's stages in a loop, with the
chain's dynamics (``pitchjax.chain``): the same arithmetic as the rollout, the
MTG set's values folded in as constants (a kernel captures no arrays).  Each
rollout's step boundaries and each step's activations (``sim.time_grid``, a
sort) are computed before it by XLA, the activations packed into numbers (a
digit in base 3 per MTG, ``_DIGITS`` to a number: one for the paper's 7 MTGs,
two for the upper body's 20).  No loads, no smoothed law, no per-row factors: the search's
program of the paper's problem and the strike objective (its flight reads the
end state only).  Off a GPU it runs in Pallas's interpreter: that is how the
tests check it against the rollout, not a fast path.
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as pltriton

from pitchjax import sim
from pitchjax.model import Model

# Rollouts per program: one per lane of a GPU's warps (4 warps of 32).
BLOCK = 128
# The Summary's fields, nj rows each, in the kernel's output (padded to a power of two: Triton's blocks must be).
_FIELDS = ("q_min", "q_max", "qdot_peak", "mtg_peak", "q", "qdot")
# Base-3 digits (one MTG's activation, -1, 0 or 1, each) packed in one float32 number.  Unpacking divides by 3^k,
# which XLA may compute as a product by a rounded reciprocal: a quotient below 3^(D - k) is off by up to 1.2e-7 of
# it, and must stay nearer its true value than 3^-k (the gap to the next integer) for its floor to be right, so 3^D
# must stay well below 8e6.  D = 15 (3^15 < 2^24, every code exact) lost 13 digits of 5120
# (tests/test_upper_body.py); 12 leaves a margin of 16.
_DIGITS = 12


def _pow2(n: int) -> int:
  return 1 << (n - 1).bit_length()


def _folded(model: Model) -> Model:
  """``model`` with its MTG set as NumPy constants, which a kernel's trace folds in."""
  if model.dynamics != "chain":
    raise ValueError("the Pallas kernel computes the chain dynamics (load_model(dynamics='chain'))")
  params = jax.tree.map(np.asarray, model.params)
  return dataclasses.replace(model, params=params)


def _pack(active):
  """Each step's activations (..., nm), each -1, 0 or 1, as numbers (..., W): their digits in base 3, ``_DIGITS`` to
  a number, W = ceil(nm / _DIGITS)."""
  words = [active[..., k : k + _DIGITS] for k in range(0, active.shape[-1], _DIGITS)]
  # The powers of 3 in the activations' precision (float64 under JAX_ENABLE_X64, else float32).
  return jnp.stack([jnp.sum((w + 1) * np.asarray(3.0 ** np.arange(w.shape[-1]), w.dtype), axis=-1) for w in words], -1)


def _unpack(codes, n: int):
  """The ``n`` activations (a tuple) packed in ``codes`` (a sequence of W numbers) by ``_pack``."""
  return tuple(jnp.floor(codes[k // _DIGITS] / 3.0 ** (k % _DIGITS)) % 3 - 1 for k in range(n))


def _rows(model: Model) -> int:
  """The kernel's output rows: the Summary's fields, nj each, padded to a power of two."""
  return _pow2(len(_FIELDS) * len(model.joints))


def _kernel(model: Model, n_steps: int, integrator: str, block: int, rows_in: int):
  """The kernel of ``n_steps`` steps: boundaries (n_steps + 1, padded to ``rows_in``; block) and packed activations
  (W words of n_steps, each padded to ``rows_in``; block) to the Summary's rows (``_rows``, block)."""
  params = model.params
  step = sim.step_function(model, integrator, 0.0, None, None, stages="loop")
  dtype = params.t_max.dtype
  n_mtg, n_rows = len(model.mtgs), _rows(model)
  n_words = -(-n_mtg // _DIGITS)

  def kernel(time_ref, code_ref, out_ref):
    def body(i, carry):
      q, qdot, q_min, q_max, qdot_peak, mtg_peak = carry
      t0, h = time_ref[i], time_ref[i + 1] - time_ref[i]
      codes = [code_ref[w * rows_in + i] for w in range(n_words)]
      q, qdot, _, _, peak, _ = step(_unpack(codes, n_mtg), t0, h, q, qdot)
      # The boundary this step ends at, read as sim.read_boundaries reads it: the last of those at its time.
      t1 = time_ref[i + 1]
      read = (t1 > 0) & ((i == n_steps - 1) | (time_ref[jnp.minimum(i + 2, n_steps)] > t1))
      q_min = tuple(jnp.where(read, jnp.minimum(m, v), m) for m, v in zip(q_min, q, strict=True))
      q_max = tuple(jnp.where(read, jnp.maximum(m, v), m) for m, v in zip(q_max, q, strict=True))
      qdot_peak = tuple(jnp.where(read, jnp.maximum(p, jnp.abs(v)), p) for p, v in zip(qdot_peak, qdot, strict=True))
      mtg_peak = tuple(map(jnp.maximum, mtg_peak, peak))
      return q, qdot, q_min, q_max, qdot_peak, mtg_peak

    q0 = tuple(jnp.full((block,), v, dtype) for v in model.q0)
    qdot0 = tuple(jnp.full((block,), v, dtype) for v in model.qdot0)
    zero = tuple(jnp.zeros((block,), dtype) for _ in model.joints)
    init = (q0, qdot0, q0, q0, tuple(map(jnp.abs, qdot0)), zero)
    q, qdot, q_min, q_max, qdot_peak, mtg_peak = jax.lax.fori_loop(0, n_steps, body, init)
    fields = dict(q_min=q_min, q_max=q_max, qdot_peak=qdot_peak, mtg_peak=mtg_peak, q=q, qdot=qdot)
    rows = [v for name in _FIELDS for v in fields[name]]
    for r in range(n_rows):
      out_ref[r] = rows[r] if r < len(rows) else jnp.zeros((block,), dtype)

  return kernel


@functools.cache
def summaries(model: Model, n_steps: int, dt: float, integrator: str = sim.DEFAULT_INTEGRATOR, interpret=None):
  """A traceable function of a batch (B, 2 nm) of timing vectors (s) to their rollouts' ``sim.Summary`` (no loads).

  The same rollout as ``sim.rollout(model, x, n_steps, dt, integrator)``, its
  ``sim.summarize``; the batch is padded to a multiple of ``BLOCK`` inside.
  ``interpret``: run in Pallas's interpreter (None: unless on a GPU).
  """
  folded = _folded(model)
  interpret = jax.default_backend() != "gpu" if interpret is None else interpret
  steps = n_steps + model.n_timings  # sim.time_grid's
  rows_in = _pow2(steps + 1)
  n_joints, n_rows = len(model.joints), _rows(model)

  def run(x):
    b = x.shape[0]
    block = min(BLOCK, _pow2(b))
    padded = -(-b // block) * block
    xp = jnp.concatenate([x, jnp.repeat(x[-1:], padded - b, axis=0)]) if padded > b else x
    time, active = jax.vmap(lambda xi: sim.time_grid(xi, n_steps, n_steps * dt))(xp)
    time = jnp.concatenate([time, jnp.repeat(time[:, -1:], rows_in - steps - 1, axis=1)], axis=1).T
    code = _pack(active)  # (padded, steps, W)
    code = jnp.concatenate([code, jnp.repeat(code[:, -1:], rows_in - steps, axis=1)], axis=1)
    code = code.transpose(2, 1, 0).reshape(-1, padded)  # word w's step i at row w * rows_in + i
    out = pl.pallas_call(
      _kernel(folded, steps, integrator, block, rows_in),
      out_shape=jax.ShapeDtypeStruct((n_rows, padded), x.dtype),
      grid=(padded // block,),
      in_specs=[
        pl.BlockSpec((rows_in, block), lambda i: (0, i)),
        pl.BlockSpec((code.shape[0], block), lambda i: (0, i)),
      ],
      out_specs=pl.BlockSpec((n_rows, block), lambda i: (0, i)),
      interpret=interpret,
      # Triton's lowering: jax 0.10's default, Mosaic GPU, runs out of shared memory (docs/speed.md).
      compiler_params=pltriton.CompilerParams(),
    )(time, code)
    out = out[:, :b].T
    fields = {name: out[:, n_joints * k : n_joints * (k + 1)] for k, name in enumerate(_FIELDS)}
    ball_pos, ball_vel = jax.vmap(functools.partial(sim.ball_state, model))(fields["q"], fields["qdot"])
    return sim.Summary(**fields, load_peak=None, ball_pos=ball_pos, ball_vel=ball_vel)

  return run
