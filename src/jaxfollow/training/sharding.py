"""Data parallelism over all JAX devices with ``jax.sharding`` (GSPMD).

A 1-D :class:`jax.sharding.Mesh` named ``"data"`` holds every device; a
batch is split along its leading axis (``PartitionSpec("data")``) and the
train state is replicated (``PartitionSpec()``).  The model's step functions
are written for the global batch; XLA inserts the gradient all-reduce.
Random bits are drawn for the global shape with the partitionable threefry
PRNG, so dropout masks do not depend on how many devices share the batch.

Multi-host: call ``jax.distributed.initialize()`` first; ``jax.devices()``
then lists every host's devices and the same mesh spans them; every process
builds the same global batch (deterministic in the step) and
:func:`shard_batch` hands its contiguous slice to
``jax.make_array_from_process_local_data``.  Only the single-host path is
tested.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "data"


def make_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """1-D mesh over ``devices`` (default: all of ``jax.devices()``)."""
    devs = list(jax.devices() if devices is None else devices)
    if not devs:
        raise ValueError("no JAX devices")
    return Mesh(np.asarray(devs), (AXIS,))


def batch_sharding(mesh: Mesh) -> NamedSharding:
    """Leading (batch) axis split over the mesh."""
    return NamedSharding(mesh, PartitionSpec(AXIS))


def replicated(mesh: Mesh) -> NamedSharding:
    """The same full copy on every device."""
    return NamedSharding(mesh, PartitionSpec())


def check_batch_size(batch_size: int, mesh: Mesh, what: str = "train.batch_size") -> None:
    """``ValueError`` unless ``batch_size`` divides by the number of devices."""
    n = mesh.devices.size
    if batch_size < 1 or batch_size % n:
        raise ValueError(
            f"{what}={batch_size} must be a positive multiple of the {n} devices in use "
            f"(data parallel splits each batch evenly); choose e.g. {max(n, (batch_size // n) * n or n)}"
        )


def shard_batch(batch: Any, mesh: Mesh) -> Any:
    """Put a host pytree of arrays with a leading batch axis onto the mesh, split on that axis."""
    sharding = batch_sharding(mesh)
    n = jax.process_count()
    if n > 1:  # every process holds the global batch; each contributes its contiguous slice (untested)
        i = jax.process_index()

        def local(x):
            x = np.asarray(x)
            b = x.shape[0] // n
            return jax.make_array_from_process_local_data(sharding, x[i * b:(i + 1) * b], x.shape)

        return jax.tree.map(local, batch)
    return jax.device_put(batch, sharding)


def replicate(tree: Any, mesh: Mesh) -> Any:
    """Put a pytree fully on every device of the mesh."""
    return jax.device_put(tree, replicated(mesh))


def jit_sharded(fn: Callable, mesh: Mesh, batch_argnums: Sequence[int], n_args: int, donate_argnums=(), n_out: int | None = None) -> Callable:
    """``jax.jit`` with batch arguments split over the mesh and all else replicated.

    Args:
      fn: pure function of ``n_args`` positional arguments.
      batch_argnums: which arguments carry a leading batch axis.
      n_out: if given, the output is a tuple of ``n_out`` replicated values
        (otherwise one replicated pytree).
    """
    rep, bat = replicated(mesh), batch_sharding(mesh)
    in_sh = tuple(bat if i in batch_argnums else rep for i in range(n_args))
    out_sh = rep if n_out is None else tuple(rep for _ in range(n_out))
    return jax.jit(fn, in_shardings=in_sh, out_shardings=out_sh, donate_argnums=donate_argnums)
