import functools

import jax
import pytest

import envs.maze as M


@functools.lru_cache(maxsize=None)
def batched_reset(name: str):
    return jax.jit(jax.vmap(M.make(name).reset))


@functools.lru_cache(maxsize=None)
def batched_replay(name: str):
    """jit(vmap(scan(step))): states[B], actions[B, T] -> (obs, reward, terminated, truncated)[B, T]."""
    env = M.make(name)

    def replay(state, actions):
        def body(s, a):
            ts = env.step(s, a)
            return ts.state, (env.observe(ts.state), ts.reward, ts.terminated, ts.truncated)

        return jax.lax.scan(body, state, actions)[1]

    return jax.jit(jax.vmap(replay))


@pytest.fixture
def key():
    return jax.random.PRNGKey(0)
