"""vmap inside scan equals single runs; same seed, same result; auto-reset keeps episodes valid."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M


def _rollout(env, key, steps):
    k_reset, k_act = jax.random.split(key)
    state = env.reset(k_reset)
    actions = jax.random.randint(k_act, (steps,), 0, env.num_actions)

    def body(s, a):
        ts = env.step(s, a)
        return ts.state, (env.observe(ts.state), ts.reward, ts.terminated, ts.truncated)

    return jax.lax.scan(body, state, actions)[1]


@pytest.mark.parametrize("name", ["MultiRoom-N4-S5", "KeyCorridor-S3R3"])
def test_vmap_scan_equals_single_runs(name):
    env = M.make(name)
    keys = jax.random.split(jax.random.PRNGKey(3), 64)
    batched = jax.jit(jax.vmap(lambda k: _rollout(env, k, 40)))(keys)
    single = jax.jit(lambda k: _rollout(env, k, 40))
    for i in range(64):
        for a, b in zip(jax.tree.leaves(single(keys[i])), jax.tree.leaves(batched), strict=False):
            np.testing.assert_array_equal(a, b[i])


def test_same_seed_same_layout_different_seed_different_layout():
    env = M.make("MultiRoom-N6")
    reset = jax.jit(env.reset)
    a, b = reset(jax.random.PRNGKey(5)), reset(jax.random.PRNGKey(5))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=False):
        np.testing.assert_array_equal(x, y)
    c = reset(jax.random.PRNGKey(6))
    assert not np.array_equal(a.grid, c.grid)


@pytest.mark.parametrize("mode", ["pool", "fresh"])
def test_autoreset_restarts_done_envs(mode):
    env = M.make("MultiRoom-N2-S4")
    ar = M.AutoReset(env, mode=mode, pool_size=32, refresh=4, period=3)
    s = ar.reset(jax.random.PRNGKey(0), 16)

    @jax.jit
    def run(s, key):
        def body(s, k):
            s, ts = ar.step(s, jax.random.randint(k, (16,), 0, 7))
            return s, (ts.done, ts.state.step_count, ts.reward)

        return jax.lax.scan(body, s, jax.random.split(key, 100))

    s, (done, count, reward) = run(s, jax.random.PRNGKey(1))
    done, count = np.asarray(done), np.asarray(count)
    assert done.sum() >= 16  # max_steps is 40, so every env finished at least twice
    assert np.all(count[done] == 0), "a finished env must restart at step 0"
    assert np.all(count[~done] > 0)
    assert np.all(count <= env.max_steps)
    # same seed, same rollout
    s2, (done2, _, _) = run(ar.reset(jax.random.PRNGKey(0), 16), jax.random.PRNGKey(1))
    np.testing.assert_array_equal(done, np.asarray(done2))


def test_autoreset_rejects_bad_config():
    env = M.make("MultiRoom-N2-S4")
    with pytest.raises(ValueError, match="mode"):
        M.AutoReset(env, mode="sometimes")
    with pytest.raises(ValueError, match="refresh"):
        M.AutoReset(env, pool_size=4, refresh=8)
    with pytest.raises(ValueError, match="period"):
        M.AutoReset(env, period=0)


def test_autoreset_pool_is_refreshed_on_its_period():
    env = M.make("DoorKey-8x8")
    ar = M.AutoReset(env, pool_size=8, refresh=2, period=4)
    s = ar.reset(jax.random.PRNGKey(0), 4)
    grids = [np.asarray(s.pool.grid)]
    step = jax.jit(ar.step)
    for _ in range(8):
        s, _ = step(s, jnp.zeros(4, jnp.int32))
        grids.append(np.asarray(s.pool.grid))
    changed = [not np.array_equal(a, b) for a, b in zip(grids[:-1], grids[1:], strict=True)]
    assert changed == [False, False, False, True] * 2  # slots 0-1 at step 4, slots 2-3 at step 8
    assert np.array_equal(grids[8][4:], grids[0][4:])


def test_for_batch_pool_follows_the_batch():
    env = M.make("MultiRoom-N6")
    sizes = {b: M.AutoReset.for_batch(env, b).pool_size for b in (1, 64, 1024, 4096)}
    assert 64 <= sizes[1] < 128 and 64 <= sizes[64] < 128  # small batches keep MIN_POOL layouts
    assert 1024 <= sizes[1024] < 1024 + 128 and 4096 <= sizes[4096] < 4096 + 512
    ar = M.AutoReset.for_batch(env, 64)
    s = jax.jit(ar.reset, static_argnums=1)(jax.random.PRNGKey(0), 64)
    assert s.pool.grid.shape[0] == ar.pool_size
    with pytest.raises(ValueError, match="batch_size"):
        M.AutoReset.for_batch(env, 0)
    with pytest.raises(ValueError, match="episode_len"):
        M.AutoReset.for_batch(env, 8, episode_len=0)


def test_autoreset_reports_the_final_state_of_ended_episodes():
    env = M.make("MultiRoom-N2-S4")
    ar = M.AutoReset.for_batch(env, 8)
    s = ar.reset(jax.random.PRNGKey(0), 8)
    step = jax.jit(ar.step)
    ended = 0
    for _ in range(env.max_steps):
        before = s.env_state
        s, ts = step(s, jnp.full(8, 6, jnp.int32))  # `done` actions: every episode is truncated at max_steps
        done = np.asarray(ts.done)
        np.testing.assert_array_equal(np.asarray(ts.final_state.step_count), np.asarray(before.step_count) + 1)
        np.testing.assert_array_equal(np.asarray(ts.final_state.grid)[~done], np.asarray(ts.state.grid)[~done])
        if done.any():
            assert np.all(np.asarray(ts.final_state.step_count)[done] == env.max_steps)
            assert np.all(np.asarray(ts.state.step_count)[done] == 0)
            np.testing.assert_array_equal(np.asarray(ts.final_state.grid)[done], np.asarray(before.grid)[done])
            ended += int(done.sum())
    assert ended == 8


def test_restart_resets_only_the_done_envs():
    env = M.make("KeyCorridor-S3R3")
    ar = M.AutoReset.for_batch(env, 4, episode_len=10)
    s = ar.reset(jax.random.PRNGKey(1), 4)
    moved = jax.vmap(env.step)(s.env_state, jnp.full(4, 2, jnp.int32)).state
    done = jnp.array([True, False, True, False])
    s2 = jax.jit(ar.restart)(s, moved, done)
    counts = np.asarray(s2.env_state.step_count)
    assert list(counts) == [0, 1, 0, 1]
    np.testing.assert_array_equal(np.asarray(s2.env_state.grid)[1], np.asarray(moved.grid)[1])
