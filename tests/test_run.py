"""`vfs_jax.run.Ahead`: a program compiled in the background gives the jitted function's results, and falls
back to the jit for other shapes or a failed compile."""

import chex
import jax
import jax.numpy as jnp

from vfs_jax.run import Ahead


def test_ahead_equals_the_jit_and_falls_back():
    f = jax.jit(lambda s: {"y": jnp.cumsum(s["x"]) * s["a"], "n": s["x"].shape[0]})
    tree = {"x": jnp.arange(5.0), "a": jnp.float32(2.0)}
    ahead = Ahead(f, jax.eval_shape(lambda: tree))
    exe = ahead._future.result()  # compiled in the background, for the abstract tree
    assert exe is not None
    chex.assert_trees_all_equal(ahead(tree), f(tree))
    other = {"x": jnp.arange(7.0), "a": jnp.float32(3.0)}  # another shape: the jitted function serves it
    chex.assert_trees_all_equal(ahead(other), f(other))
    broken = Ahead(f, {"x": jax.ShapeDtypeStruct((3,), jnp.float32)})  # no "a": the compile fails
    chex.assert_trees_all_equal(broken(tree), f(tree))
