"""`vmap_chunked`: a vmap that can run its batch a few items at a time (the same values).

On XLA:CPU one vmap over a large batch materialises every intermediate for the whole batch (a critic's
per-pose maps are ~0.3 MB per observation), and a vmapped `while_loop` runs until its slowest item ends.
A sequential `lax.map` over chunks of a few items keeps intermediates in cache and lets each chunk's loop
stop early: measured 1.5-2x faster for the maze critics and learned skills at batch 1024 (docs/BENCHMARKS.md).
On an accelerator the plain vmap is the right shape, so callers pass `cpu_chunk(n)`.
"""

import jax


def cpu_chunk(n: int | None) -> int | None:
    """`n` on a CPU backend, None (one vmap) elsewhere."""
    return n if jax.default_backend() == "cpu" else None


def vmap_chunked(fn, *args, chunk: int | None = None):
    """`jax.vmap(fn)(*args)`, or `lax.map` over groups of `chunk` items (each vmapped) when the batch is
    larger than `chunk`; the remainder, if any, is one more vmapped group."""
    if chunk is not None and chunk < 1:
        raise ValueError(f"vmap_chunked: chunk must be >= 1 or None, got {chunk}")
    if chunk is None or jax.tree.leaves(args)[0].shape[0] <= chunk:
        return jax.vmap(fn)(*args)
    return jax.lax.map(lambda a: fn(*a), args, batch_size=chunk)
