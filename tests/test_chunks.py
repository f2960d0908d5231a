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
