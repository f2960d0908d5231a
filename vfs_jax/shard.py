"""Spreading independent runs (seeds x sweep configs) over the local devices with `jax.sharding`.

Every training loop here is vmapped over a leading run axis; the runs share nothing, so placing that
axis on a one-dimensional mesh ("runs") lets XLA's partitioner run each device's slice of runs with no
communication at all. The run count is padded to a multiple of the device count by repeating the last
run (`pad`); callers drop the padding from their results. One code path serves 1..N devices.
"""

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "runs"


def mesh(n_devices: int | None = None) -> Mesh:
    """A 1-D mesh over the first `n_devices` local devices (all of them by default)."""
    devs = jax.local_devices()
    n = len(devs) if n_devices is None else n_devices
    if isinstance(n, bool) or int(n) != n or not 1 <= n <= len(devs):
        raise ValueError(f"devices must be an int in 1..{len(devs)} (the local devices), got {n_devices!r}")
    return Mesh(np.asarray(devs[:n]), (AXIS,))


def padded(n_runs: int, m: Mesh) -> int:
    return -(-n_runs // m.size) * m.size


def pad(tree, n_runs: int, m: Mesh):
    """Repeat the last run along the leading axis up to a multiple of the mesh size."""
    extra = padded(n_runs, m) - n_runs
    if not extra:
        return tree
    return jax.tree.map(lambda x: np.concatenate([np.asarray(x), np.repeat(np.asarray(x)[-1:], extra, 0)]), tree)


def put(tree, m: Mesh):
    """Place every leaf's leading (run) axis on the mesh; scalars are replicated."""
    def one(x):
        spec = PartitionSpec(AXIS) if np.ndim(x) >= 1 else PartitionSpec()
        return jax.device_put(x, NamedSharding(m, spec))

    return jax.tree.map(one, tree)
