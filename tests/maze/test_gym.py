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


def test_vector_env_autoresets_and_keeps_device_arrays_on_request():
    import jax

    venv = gym.make_vec("VFS/MultiRoom-N2-S4-v0", num_envs=8, vectorization_mode="vector_entry_point",
                        device_arrays=True)
    obs, _ = venv.reset(seed=0)
    assert isinstance(obs, jax.Array) and obs.shape == (8, 25, 25, 3)
    finished = 0
    for t in range(45):
        obs, rew, term, trunc, info = venv.step(np.random.default_rng(t).integers(0, 7, 8))
        finished += int((term | trunc).sum())
        if (term | trunc).any():
            assert isinstance(info["final_obs"], jax.Array) and info["_final_obs"].tolist() == (term | trunc).tolist()
    assert finished >= 8  # max_steps is 40: every env truncated at least once and restarted
    assert isinstance(rew, jax.Array) and rew.shape == (8,)
    venv.close()


def test_vector_env_returns_numpy_and_final_obs_like_sync_vector_env():
    venv = gym.make_vec("VFS/MultiRoom-N2-S4-v0", num_envs=4, vectorization_mode="vector_entry_point")
    obs, info = venv.reset(seed=1)
    assert type(obs) is np.ndarray and info == {}
    prev = obs
    seen = 0
    for _ in range(41):  # `done` actions: all four are truncated at step 40
        obs, rew, term, trunc, info = venv.step(np.full(4, 6))
        assert all(type(x) is np.ndarray for x in (obs, rew, term, trunc))
        done = term | trunc
        if done.any():
            assert info["_final_obs"].tolist() == done.tolist() and info["_final_info"].tolist() == done.tolist()
            for i in range(4):
                if done[i]:
                    np.testing.assert_array_equal(info["final_obs"][i], prev[i])  # `done` leaves obs as it was
                    seen += 1
                else:
                    assert info["final_obs"][i] is None
        else:
            assert info == {}
        prev = obs
    assert seen == 4


def test_vector_env_works_under_gymnasium_vector_wrappers():
    from gymnasium.wrappers.vector import ClipReward, RecordEpisodeStatistics

    venv = RecordEpisodeStatistics(gym.make_vec("VFS/MultiRoom-N2-S4-v0", num_envs=4,
                                                vectorization_mode="vector_entry_point"))
    venv.reset(seed=0)
    for _ in range(40):
        _, _, term, trunc, info = venv.step(np.full(4, 6))
    assert trunc.all() and info["_episode"].all()  # the wrapper saw every episode end at step 40
    assert info["episode"]["l"].tolist() == [40] * 4 and info["episode"]["r"].tolist() == [0.0] * 4
    clipped = ClipReward(gym.make_vec("VFS/MultiRoom-N2-S4-v0", num_envs=2, vectorization_mode="vector_entry_point"),
                         0.0, 0.5)
    clipped.reset(seed=0)
    _, rew, *_ = clipped.step(np.zeros(2, np.int64))
    assert rew.shape == (2,) and np.all(rew <= 0.5)


@pytest.mark.parametrize("bad", [[7, 0, 0, 0], [-1, 0, 0, 0], [2.7, 0, 0, 0], [0, 0, 0], [[0, 0, 0, 0]]])
def test_vector_env_rejects_invalid_actions(bad):
    venv = gym.make_vec("VFS/MultiRoom-N2-S4-v0", num_envs=4, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="actions must be 4 ints"):
        venv.step(np.asarray(bad))


@pytest.mark.parametrize("bad", [2.7, 1.9, True, -1, 7, "2"])
def test_single_env_rejects_invalid_actions(bad):
    env = gym.make("VFS/MultiRoom-N2-S4-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be an int"):
        env.step(bad)


def test_gym_make_rejects_a_conflicting_name():
    with pytest.raises(ValueError, match="builds MultiRoom-N6"):
        gym.make("VFS/MultiRoom-N6-v0", name="FourRooms")
    with pytest.raises(ValueError, match="builds MultiRoom-N6"):
        gym.make_vec("VFS/MultiRoom-N6-v0", num_envs=2, vectorization_mode="vector_entry_point", name="FourRooms")


def test_module_prefixed_id_and_vector_batch_check():
    env = gym.make("envs.maze:VFS/FourRooms-v0")
    assert env.unwrapped.maze.name == "FourRooms"
    with pytest.raises(ValueError, match="num_envs"):
        gym.make_vec("VFS/FourRooms-v0", num_envs=0, vectorization_mode="vector_entry_point")
