"""The gymnasium front ends pass gymnasium's checker and agree with the functional API."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs.maze as M


@pytest.mark.parametrize("name", ["MultiRoom-N2-S4", "KeyCorridor-S3R3"])
def test_single_env_passes_check_env(name):
    env = gym.make(f"VFS/{name}-v0", render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    obs, _ = env.reset(seed=0)
    assert obs.shape == M.make(name).obs_shape and obs.dtype == np.uint8
    frame = env.render()
    assert frame.shape == (obs.shape[1] * 32, obs.shape[0] * 32, 3)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(9)


def test_single_env_follows_the_functional_step():
    env = gym.make("VFS/DoorKey-8x8-v0").unwrapped
    env.reset(seed=3)
    s = env._state
    for a in [2, 2, 1, 2, 3, 5, 0, 2]:
        obs, r, te, tr, _ = env.step(a)
        ts = M.step(s, a)
        s = ts.state
        np.testing.assert_array_equal(obs, np.asarray(M.observe(s)))
        assert r == float(ts.reward) and te == bool(ts.terminated) and tr == bool(ts.truncated)


def test_vector_env_keeps_batch_on_device_and_autoresets():
    import jax

    venv = gym.make_vec("VFS/MultiRoom-N2-S4-v0", num_envs=8, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=0)
    assert isinstance(obs, jax.Array) and obs.shape == (8, 25, 25, 3)
    finished = 0
    for t in range(45):
        obs, rew, term, trunc, _ = venv.step(np.random.default_rng(t).integers(0, 7, 8))
        finished += int((term | trunc).sum())
    assert finished >= 8  # max_steps is 40: every env truncated at least once and restarted
    assert isinstance(rew, jax.Array) and rew.shape == (8,)
    venv.close()
