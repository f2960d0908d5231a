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


def test_windows_follow_one_stream_and_skip_unfinished_ones():
    """Two envs written a row at a time: a window is one env's consecutive transitions, never reaching past
    the newest row, and after wrap-around it starts no earlier than the oldest row still held."""
    buf = replay.init(8, {"x": jnp.int32(0)})
    for t in range(5):  # rows t = 0..4 of (env 0, env 1) = (10 t, 10 t + 1); row 0 is overwritten
        buf = replay.add(buf, {"x": jnp.array([10 * t, 10 * t + 1])})
    w = np.asarray(replay.sample_windows(buf, jax.random.PRNGKey(0), 500, 3, 2)["x"])
    assert w.shape == (500, 3)
    assert (np.diff(w, axis=1) == 10).all()  # one env, consecutive rows
    starts = set(w[:, 0].tolist())
    assert starts == {10, 11, 20, 21}  # rows 1 and 2: the windows from rows 3 and 4 would need rows 5, 6
    with pytest.raises(ValueError, match="multiple of stride"):
        replay.sample_windows(replay.init(7, {"x": jnp.int32(0)}), jax.random.PRNGKey(0), 1, 2, 2)
