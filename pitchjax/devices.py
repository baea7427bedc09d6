"""Spreading a batch of rollouts over the local devices.

On a CPU, XLA runs a vmapped MJX rollout one core at a time, and its single CPU
device runs it several times slower per rollout than the same program
partitioned over several host devices (benchmarks/results/throughput.md). So,
unless the user has chosen otherwise, pitchjax asks XLA for one host device per
available core (``--xla_force_host_platform_device_count``) before JAX starts,
and ``shard`` splits every batch over all local devices, CPUs or GPUs alike,
along a one-axis mesh, padded to one of a few sizes so that batches of many
sizes share a few compiled programs.
"""

import functools
import os

import jax
import jax.numpy as jnp
import numpy as np
from jax._src import xla_bridge

_FLAG = "--xla_force_host_platform_device_count"
# XLA's CPU collectives abort the process (SIGABRT: "Termination timeout for `all reduce` ... of 40 seconds exceeded")
# when one host device's thread reaches a collective 40 s after another, a guard against deadlock.  On a loaded
# machine a device's thread can be starved that long: seen here on 2026-12-23 (two processes of pitchjax on the
# 2-core CPU, one of them aborting in a rollout), and reproduced with a program whose device 0 computes 4 s before
# an all-reduce under a 2 s limit.  The limit is raised to 10 minutes, unless the user has set it.  (It is not
# only starvation: on 2026-12-24 an all-reduce waited the whole 10 minutes for its second device, a deadlock in a
# stream of eager programs on sharded arrays, which ``to_host`` keeps out of pitchjax: docs/speed.md.)
_COLLECTIVE_TIMEOUT = "--xla_cpu_collective_call_terminate_timeout_seconds"
_COLLECTIVE_TIMEOUT_S = 600


def available_cores() -> int:
  """The CPU cores this process may run on."""
  return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def configure_host_devices() -> None:
  """Gives XLA one CPU device per available core, unless XLA_FLAGS sets a count, and a collective's limit of
  ``_COLLECTIVE_TIMEOUT_S`` unless it sets one; nothing once JAX has started.

  Importing JAX does not start it; its first computation or device query does.
  ``pitchjax/__init__.py`` calls this before anything else can; afterwards it
  changes nothing.
  """
  if xla_bridge.backends_are_initialized():
    return
  flags = os.environ.get("XLA_FLAGS", "")
  if _FLAG not in flags:
    flags += f" {_FLAG}={available_cores()}"
  if _COLLECTIVE_TIMEOUT not in flags:
    flags += f" {_COLLECTIVE_TIMEOUT}={_COLLECTIVE_TIMEOUT_S}"
  os.environ["XLA_FLAGS"] = flags.strip()


@functools.cache
def _sharding():
  devices = jax.local_devices()
  mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
  return len(devices), jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))


def map_over_batch(f):
  """``f``, a function of batches (B, ...), run by every device on its share of a batch ``shard`` split
  (``jax.shard_map``): for a program XLA cannot split itself, such as a Pallas kernel."""
  _, sharding = _sharding()
  return jax.shard_map(f, mesh=sharding.mesh, in_specs=sharding.spec, out_specs=sharding.spec, check_vma=False)


# The smallest padded batch, per device: a CPU core runs 4 rollouts in about
# the time of one, a GPU 4096 in about the time of 100, launch-bound below
# (benchmarks/results/throughput.md, throughput_gpu.md).  Every smaller batch
# shares its program: on a GPU, a whole default search compiles one size.
MIN_BATCH = {"cpu": 4, "gpu": 4096}


def padded_size(b: int) -> int:
  """The size ``shard`` pads a batch of ``b`` to: a ladder of four sizes an octave, from ``MIN_BATCH`` per device.

  On two CPU devices: 8, 10, 12, 14, 16, 20, 24, 28, 32, 40, ...: at most 25 %
  more rollouts, and few programs to compile (one per size) however a
  search's batches vary; each a multiple of the device count.
  """
  n, _ = _sharding()
  b = max(b, n * MIN_BATCH.get(jax.default_backend(), MIN_BATCH["cpu"]))
  step = 1 << max(b.bit_length() - 3, 0)
  size = -(-b // step) * step
  return size + (-size % n)


def shard(batch):
  """Pads a batch (B, ...), or a pytree of them, to ``padded_size(B)`` and splits it over the devices.

  Returns:
    ``(batch, b)``: the padded, sharded batch (its extra rows repeat the last
    row) and the original batch size ``b``, to slice the results with.
  """
  _, sharding = _sharding()
  b = jax.tree.leaves(batch)[0].shape[0]
  pad = padded_size(b) - b

  def one(x):
    # A concrete batch is padded on the host: in jnp, each batch size's concatenation was a program of its own to
    # compile (five a size, 60 of a default run's 195 on a GPU: docs/speed.md, "A cold run's compiles").
    xp = jnp if isinstance(x, jax.core.Tracer) else np
    x = xp.asarray(x)
    if pad:
      x = xp.concatenate([x, xp.repeat(x[-1:], pad, axis=0)])
    return jax.device_put(x, sharding)

  return jax.tree.map(one, batch), b


def to_host(tree, b):
  """The first ``b`` rows of every leaf, as NumPy arrays: a batch that ``shard`` padded, cut back on the host.

  Each device's rows are copied to the host as they are: no program runs, where
  ``unpad``'s slice of a sharded array is a program with a collective (an
  all-gather across the host's devices), and XLA's CPU collectives have
  deadlocked on a stream of such programs (docs/speed.md, "Host devices").
  """
  return jax.tree.map(lambda a: np.asarray(a)[:b], tree)


def unpad(tree, b):
  """The first ``b`` rows of every leaf: a batch that ``shard`` padded, cut back; the tree itself if none was added."""
  if all(a.shape[0] == b for a in jax.tree.leaves(tree)):
    return tree
  return jax.tree.map(lambda a: a[:b], tree)
