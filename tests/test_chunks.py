"""`vfs_jax.chunks`: a chunked vmap gives the plain vmap's values, nested or not, with shared arguments and
a batch that is not a multiple of the chunk; bad sizes fail with the field named."""

import chex
import jax
import jax.numpy as jnp
import pytest

from vfs_jax import chunks
from vfs_jax.chunks import chunked


def _f(w, x):
    return {"y": jnp.tanh(x["a"] @ w), "n": jnp.sum(x["a"]) * x["b"]}


def test_chunked_vmap_equals_vmap_and_runs_in_chunks():
    w = jax.random.normal(jax.random.PRNGKey(0), (3, 2))
    x = {"a": jax.random.normal(jax.random.PRNGKey(1), (10, 3)), "b": jnp.arange(10.0)}
    got = jax.jit(jax.vmap(chunked(_f, 4), in_axes=(None, 0)))(w, x)
    chex.assert_trees_all_close(got, jax.vmap(_f, in_axes=(None, 0))(w, x), rtol=0, atol=0)
    # 10 items in chunks of 4: a scan of 2 chunks (and a vmap of the 2 left over), not one vmap of 10
    eqns = jax.make_jaxpr(jax.vmap(chunked(_f, 4), in_axes=(None, 0)))(w, x).jaxpr.eqns
    assert [e.params["length"] for e in eqns if e.primitive.name == "scan"] == [2]
    assert not [e for e in jax.make_jaxpr(jax.vmap(chunked(_f, 16), in_axes=(None, 0)))(w, x).jaxpr.eqns
                if e.primitive.name == "scan"]  # a batch within one chunk is one vmap
    xx = jax.tree.map(lambda v: jnp.stack([v, 2 * v]), x)  # nested: an outer axis rides along in each chunk
    got = jax.jit(jax.vmap(jax.vmap(chunked(_f, 4), in_axes=(None, 0)), in_axes=(None, 0)))(w, xx)
    chex.assert_trees_all_close(got, jax.vmap(jax.vmap(_f, in_axes=(None, 0)), in_axes=(None, 0))(w, xx),
                                rtol=0, atol=0)
    ws = jnp.stack([w, -w])  # a batched "shared" argument is mapped with the items
    got = jax.vmap(chunked(_f, 1))(ws, jax.tree.map(lambda v: v[:2], x))
    chex.assert_trees_all_close(got, jax.vmap(_f)(ws, jax.tree.map(lambda v: v[:2], x)), rtol=0, atol=0)
    chex.assert_trees_all_close(chunked(_f, 4)(w, jax.tree.map(lambda v: v[0], x)),
                                _f(w, jax.tree.map(lambda v: v[0], x)), rtol=0, atol=0)  # unbatched


def test_chunk_sizes_resolve_and_fail_fast():
    assert chunked(_f, 0) is _f
    assert chunks.resolve(None) == (chunks.CPU_SIZE if jax.default_backend() == "cpu" else 0)
    assert chunks.resolve(8) == 8
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="chunk size must be an int >= 0"):
            chunks.resolve(bad)


def test_compacted_computes_only_the_masked_rows():
    """`compacted` gives `vmap(fn)` on the masked rows and zeros elsewhere, in ceil(count / size) trips of its
    loop (counted by a callback in `fn`), also under an outer vmap and with every row or no row masked."""
    w = jax.random.normal(jax.random.PRNGKey(0), (3, 2))
    x = {"a": jax.random.normal(jax.random.PRNGKey(1), (10, 3)), "b": jnp.arange(10.0)}
    calls = []

    def f(xi):
        jax.debug.callback(lambda: calls.append(1))
        return _f(w, xi)

    full = jax.vmap(lambda xi: _f(w, xi))(x)
    for mask in ([1, 0, 0, 1, 1, 0, 1, 0, 0, 1], [0] * 10, [1] * 10, [0, 0, 0, 0, 0, 0, 0, 0, 0, 1]):
        m = jnp.asarray(mask, bool)
        calls.clear()
        got = jax.jit(lambda m, x: chunks.compacted(f, m, x, size=3))(m, x)
        jax.effects_barrier()
        assert len(calls) == -(-sum(mask) // 3)  # one callback per trip (the vmap over a chunk calls it once)
        want = jax.tree.map(lambda v: jnp.where(m.reshape((-1,) + (1,) * (v.ndim - 1)), v, 0), full)
        chex.assert_trees_all_close(got, want, rtol=1e-6, atol=1e-7)
    ms = jnp.asarray([[1, 0, 0, 1, 1, 0, 1, 0, 0, 1], [0] * 9 + [1]], bool)  # an outer axis: runs with own masks
    xs = jax.tree.map(lambda v: jnp.stack([v, 2 * v]), x)
    got = jax.jit(jax.vmap(lambda m, x: chunks.compacted(lambda xi: _f(w, xi), m, x, size=4)))(ms, xs)
    want = jax.vmap(lambda m, x: jax.tree.map(lambda v: jnp.where(m.reshape((-1,) + (1,) * (v.ndim - 1)), v, 0),
                                              jax.vmap(lambda xi: _f(w, xi))(x)))(ms, xs)
    chex.assert_trees_all_close(got, want, rtol=1e-6, atol=1e-7)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="compacted: size must be an int >= 1"):
            chunks.compacted(f, ms[0], x, size=bad)
