"""A replay ring buffer in device memory: fixed capacity, batched insertion with wrap-around, uniform
sampling over what has been written. Pure functions over a `Buffer` pytree (vmap it over seeds)."""

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Buffer:
    data: dict  # each leaf [capacity, ...]
    pos: jax.Array  # next slot to write
    size: jax.Array  # how many slots hold data (<= capacity)

    @property
    def capacity(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[0]


def init(capacity: int, example: dict) -> Buffer:
    """An empty buffer whose items look like `example` (one transition, no batch dim)."""
    if int(capacity) != capacity or capacity < 1:
        raise ValueError(f"replay capacity must be a positive int, got {capacity!r}")
    data = jax.tree.map(lambda x: jnp.zeros((capacity,) + jnp.shape(x), jnp.asarray(x).dtype), example)
    return Buffer(data=data, pos=jnp.int32(0), size=jnp.int32(0))


def add(buf: Buffer, batch: dict) -> Buffer:
    """Write a batch of transitions (leading dim n <= capacity) at `pos`, wrapping around."""
    n = jax.tree.leaves(batch)[0].shape[0]
    cap = buf.capacity
    if n > cap:
        raise ValueError(f"replay.add: a batch of {n} does not fit a buffer of capacity {cap}")
    idx = (buf.pos + jnp.arange(n)) % cap
    data = jax.tree.map(lambda d, b: d.at[idx].set(b.astype(d.dtype)), buf.data, batch)
    return Buffer(data=data, pos=(buf.pos + n) % cap, size=jnp.minimum(buf.size + n, cap))


def sample(buf: Buffer, key: jax.Array, n: int) -> dict:
    """n transitions drawn uniformly (with replacement) from the filled slots."""
    idx = jax.random.randint(key, (n,), 0, jnp.maximum(buf.size, 1))
    return jax.tree.map(lambda d: d[idx], buf.data)


def sample_windows(buf: Buffer, key: jax.Array, n: int, length: int, stride: int) -> dict:
    """n windows of `length` consecutive transitions of one stream, each leaf [n, length, ...]. The buffer
    must be written `stride` streams at a time (one row per env, `add` of a [stride] batch), so the next
    transition of the stream at slot i is at slot i + stride; the capacity must be a multiple of `stride`.
    A window's start is uniform over the transitions whose `length - 1` successors are written (and not yet
    overwritten); where fewer are written, the windows start at the oldest slot. Episode ends inside a
    window are the caller's to cut (e.g. at the first `term | trunc`)."""
    cap = buf.capacity
    if cap % stride:
        raise ValueError(f"replay.sample_windows: capacity {cap} is not a multiple of stride {stride}")
    span = stride * (length - 1)
    oldest = (buf.pos - buf.size) % cap
    u = jax.random.randint(key, (n,), 0, jnp.maximum(buf.size - span, 1))
    idx = (oldest + u[:, None] + stride * jnp.arange(length)[None, :]) % cap
    return jax.tree.map(lambda d: d[idx], buf.data)
