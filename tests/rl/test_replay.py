"""The replay ring: wrap-around, the filled size, uniform sampling over written slots."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vfs_jax.rl import replay


def test_wrap_around_and_size():
    buf = replay.init(5, {"x": jnp.int32(0), "v": jnp.zeros(2)})
    add = jax.jit(replay.add)
    buf = add(buf, {"x": jnp.arange(3), "v": jnp.ones((3, 2))})
    assert int(buf.size) == 3 and int(buf.pos) == 3
    buf = add(buf, {"x": jnp.arange(3, 7), "v": jnp.ones((4, 2))})  # 3, 4 at the end, 5, 6 wrap to the front
    assert int(buf.size) == 5 and int(buf.pos) == 2
    assert np.asarray(buf.data["x"]).tolist() == [5, 6, 2, 3, 4]
    with pytest.raises(ValueError, match="capacity"):
        replay.add(buf, {"x": jnp.arange(6), "v": jnp.ones((6, 2))})
    with pytest.raises(ValueError, match="capacity"):
        replay.init(0, {"x": jnp.int32(0)})


def test_sampling_is_uniform_over_written_slots():
    buf = replay.init(100, {"x": jnp.int32(0)})
    buf = replay.add(buf, {"x": jnp.arange(1, 11)})  # ten of the hundred slots are written
    xs = np.asarray(replay.sample(buf, jax.random.PRNGKey(0), 20_000)["x"])
    assert set(xs.tolist()) == set(range(1, 11))  # never an unwritten (zero) slot
    counts = np.bincount(xs, minlength=11)[1:]
    expected = 20_000 / 10
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < 27.9  # chi-square, 9 dof, p = 0.001
