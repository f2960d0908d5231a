"""Spreading the training and collection loops over the local devices with `jax.sharding`.

One 2-D mesh, axes ("runs", "envs"), serves every loop and 1..N devices:
- "runs": independent runs (seeds x sweep configs, the leading vmapped axis of the maze DDQN). Runs share
  nothing, so XLA's partitioner gives each device its slice with no communication. The run count is
  padded to a multiple of the axis size by repeating the last run (`pad`); callers drop the padding.
- "envs": the env (or episode) batch inside one run. Loops mark their env-batch arrays with `constrain`;
  what is computed per env stays on its device, and a mean over the batch (a loss, hence its gradient)
  becomes an all-reduce that XLA inserts. Nothing else crosses devices.
With one device both axes have size 1 and every placement and constraint is a no-op.
"""

import math

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

AXIS = "runs"
ENVS = "envs"


def mesh(n_devices: int | None = None, envs: int = 1) -> Mesh:
    """A ("runs", "envs") mesh over the first `n_devices` local devices (default all), `envs` of them along
    the env axis (it must divide the device count)."""
    devs = jax.local_devices()
    n = len(devs) if n_devices is None else n_devices
    if isinstance(n, bool) or int(n) != n or not 1 <= n <= len(devs):
        raise ValueError(f"devices must be an int in 1..{len(devs)} (the local devices), got {n_devices!r}")
    if isinstance(envs, bool) or int(envs) != envs or envs < 1 or n % envs:
        raise ValueError(f"envs (devices along the env axis) must be a positive int dividing {n}, got {envs!r}")
    return Mesh(np.asarray(devs[:n]).reshape(n // envs, envs), (AXIS, ENVS))


def env_devices(n_devices: int, env_shards: int) -> int:
    """How many of `n_devices` a loop with `env_shards` env groups spreads along the env axis."""
    return math.gcd(n_devices, env_shards)


def padded(n_runs: int, m: Mesh) -> int:
    r = m.shape[AXIS]
    return -(-n_runs // r) * r


def pad(tree, n_runs: int, m: Mesh):
    """Repeat the last run along the leading axis up to a multiple of the mesh's run axis."""
    extra = padded(n_runs, m) - n_runs
    if not extra:
        return tree
    return jax.tree.map(lambda x: np.concatenate([np.asarray(x), np.repeat(np.asarray(x)[-1:], extra, 0)]), tree)


def put(tree, m: Mesh):
    """Place every leaf's leading (run) axis on the mesh's run axis; scalars are replicated."""
    def one(x):
        spec = P(AXIS) if np.ndim(x) >= 1 else P()
        return jax.device_put(x, NamedSharding(m, spec))

    return jax.tree.map(one, tree)


def put_envs(tree, m: Mesh):
    """Place every leaf's leading (env or episode) axis on the mesh's env axis; scalars are replicated."""
    def one(x):
        spec = P(ENVS) if np.ndim(x) >= 1 else P()
        return jax.device_put(x, NamedSharding(m, spec))

    return jax.tree.map(one, tree)


def constrain(tree, m: Mesh | None):
    """Inside a jitted loop: keep every leaf's leading axis split over the env axis (a no-op without a
    mesh or with one device on that axis). Under `vmap(..., spmd_axis_name="runs")` the run axis stays
    split too."""
    if m is None or m.shape[ENVS] == 1:
        return tree
    return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, NamedSharding(m, P(ENVS)))
                        if np.ndim(x) >= 1 else x, tree)
