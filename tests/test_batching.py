"""vmap_chunked: the same values as one vmap, whatever the chunk."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vfs_jax.batching import cpu_chunk, vmap_chunked


def test_chunks_equal_one_vmap_with_a_remainder_and_pytrees():
    x = jnp.arange(10.0)
    tree = {"a": jnp.arange(20.0).reshape(10, 2), "b": jnp.arange(10)}
    fn = lambda v, t: {"s": v * t["a"].sum() + t["b"], "w": jnp.stack([v, v ** 2])}
    want = jax.vmap(fn)(x, tree)
    for chunk in (None, 1, 3, 4, 10, 64):
        got = vmap_chunked(fn, x, tree, chunk=chunk)
        jax.tree.map(lambda g, w: np.testing.assert_allclose(np.asarray(g), np.asarray(w)), got, want)
    with pytest.raises(ValueError, match="chunk must be >= 1"):
        vmap_chunked(fn, x, tree, chunk=0)


def test_cpu_chunk_only_on_a_cpu():
    assert cpu_chunk(8) == (8 if jax.default_backend() == "cpu" else None)
    assert cpu_chunk(None) is None
