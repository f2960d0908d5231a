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


def test_a_config_key_added_later_reads_as_its_default_in_an_older_run(tmp_path):
    """`Run(defaults=)`: a stored config without a (nested) key matches a new one holding that key's default, and
    still refuses one holding another value."""
    import pytest

    from vfs_jax.run import Run, write_json

    write_json(tmp_path / "config.json", {"task": "t", "ddqn": {"lr": 1}})
    defaults = {"ddqn": {"lr": 2, "new": False}}
    Run(tmp_path, {"task": "t", "ddqn": {"lr": 1, "new": False}}, defaults=defaults)
    with pytest.raises(ValueError, match=r"different config \(differs in \['ddqn'\]\)"):
        Run(tmp_path, {"task": "t", "ddqn": {"lr": 1, "new": True}}, defaults=defaults)
    with pytest.raises(ValueError, match="different config"):
        Run(tmp_path, {"task": "t", "ddqn": {"lr": 1, "new": False}})  # without defaults: as before
