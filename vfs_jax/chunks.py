"""Chunked batching: a per-item function whose `vmap` runs a few items at a time (`lax.map(batch_size=)`).

Why: on XLA:CPU the learned skills' per-pose maps of a whole batch (1,024 states x 25 x 25 cells x 4
directions x 27 outputs: ~280 MB) stream through memory several times per op, while a chunk of 16 states
stays in the cache; the tabled body (`nets.pose_hidden`) alone ran 0.73 s unchunked against 0.1 s in chunks
of 8 at batch 1024. In the whole SMDP step the chunk size moved the rate less than this machine's noise
(docs/BENCHMARKS.md, session 20). The values are the same item by item (each item is computed by the same function;
a `while_loop` under `vmap` stops per item), only the order of the work changes. On an accelerator a
wide batch is what it wants, so the default chunk size there is 0: plain `vmap`.

`compacted(fn, mask, *args, size=)` computes `fn` only on the rows of a batch where `mask` holds (the others
are zeros), `size` rows per trip of a `while_loop`: the cost follows the number of rows that need the work.

`chunked(fn, size)` returns a function of one item; under `jax.vmap` (any nesting: the outer axes ride
along inside each chunk) its batching rule maps over the batched axis in chunks of `size`. It has no
reverse-mode gradient (`jax.custom_batching.custom_vmap`): use it on inference paths only.
"""

import jax
import jax.numpy as jnp

CPU_SIZE = 16  # docs/BENCHMARKS.md, session 20: sizes 8-64 within the noise of one another in the whole step


def default_size() -> int:
    """The chunk size for the default backend: `CPU_SIZE` on the CPU, 0 (plain vmap) elsewhere."""
    return CPU_SIZE if jax.default_backend() == "cpu" else 0


def resolve(size: int | None) -> int:
    """`size`, or the backend's default for None; a negative size is a ValueError."""
    if size is None:
        return default_size()
    if isinstance(size, bool) or int(size) != size or size < 0:
        raise ValueError(f"chunk size must be an int >= 0 (0: plain vmap) or None (the backend's default), "
                         f"got {size!r}")
    return int(size)


def chunked(fn, size: int | None = None):
    """`fn` (a function of one item, pytree arguments) whose `vmap` runs `size` items at a time (0: plain
    vmap; None: `default_size()`). Unbatched arguments (e.g. params) are shared by every chunk."""
    size = resolve(size)
    if size == 0:
        return fn

    def call(*args):
        leaves, tree = jax.tree.flatten(args)
        raw = lambda xs: fn(*jax.tree.unflatten(tree, list(xs)))

        @jax.custom_batching.custom_vmap
        def one(*xs):
            return raw(xs)

        @one.def_vmap
        def rule(axis_size, in_batched, *xs):
            batched = [x for x, b in zip(xs, in_batched, strict=True) if b]

            def item(bs):
                it = iter(bs)
                return raw([next(it) if b else x for x, b in zip(xs, in_batched, strict=True)])

            out = jax.vmap(item)(batched) if axis_size <= size else jax.lax.map(item, batched, batch_size=size)
            return out, jax.tree.map(lambda _: True, out)

        return one(*leaves)

    return call


def compacted(fn, mask, *args, size: int):
    """`vmap(fn)(*args)` on the rows where `mask` (bool[n]) holds, zeros elsewhere, computed `size` rows at a
    time in a `while_loop` whose trip count is the number of masked chunks: work skipped for the rows that do
    not need it (e.g. the GoTo maps of the executions that run no learned skill). Under an outer `vmap` the
    loop runs the most trips any batch member needs. The masked rows equal `vmap(fn)`'s row by row (the same
    function per row; only the batch width of the work changes). Inference only (no gradient through the loop)."""
    n = mask.shape[0]
    if isinstance(size, bool) or int(size) != size or size < 1:
        raise ValueError(f"compacted: size must be an int >= 1, got {size!r}")
    size = min(int(size), n)
    pad = (-n) % size
    order = jnp.concatenate([jnp.argsort(~mask, stable=True), jnp.full(pad, n, jnp.int32)]).astype(jnp.int32)
    trips = (mask.sum() + size - 1) // size
    one = jax.tree.map(lambda x: x[:size], args)
    shapes = jax.eval_shape(lambda a: jax.vmap(fn)(*a), one)
    out = jax.tree.map(lambda s: jnp.zeros((n + 1,) + s.shape[1:], s.dtype), shapes)  # row n: a sink

    def body(carry):
        i, out = carry
        idx = jax.lax.dynamic_slice_in_dim(order, i * size, size)
        take = jnp.minimum(idx, n - 1)
        part = jax.vmap(fn)(*jax.tree.map(lambda x: x[take], args))
        rows = jnp.where((idx < n) & mask[take], idx, n)  # unmasked rows of the last chunk go to the sink
        return i + 1, jax.tree.map(lambda o, p: o.at[rows].set(p), out, part)

    _, out = jax.lax.while_loop(lambda c: c[0] < trips, body, (jnp.int32(0), out))
    return jax.tree.map(lambda o: o[:n], out)
