"""A2C for the GoTo skills: GAE on hand examples, learning on a small room, same seed same params."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vfs_jax.rl.actor_critic import A2C, A2CConfig, gae
from vfs_jax.skills import OraclePolicy, default_library
from vfs_jax.skills.executor import execute
from vfs_jax.skills.learned import LearnedPolicy, SkillNet, goto_ids
from vfs_jax.skills.starts import DYNAMICS, StartSampler, filled

LIB = default_library()


def test_gae_hand_example():
    # one env, three steps, reward 1 at the last, gamma 0.5, lambda 1: advantages are returns - values
    r = jnp.array([[0.0], [0.0], [1.0]])
    v = jnp.array([[0.1], [0.2], [0.3]])
    d = jnp.array([[False], [False], [True]])
    adv, ret = gae(r, v, d, jnp.zeros(1), 0.5, 1.0)
    np.testing.assert_allclose(ret[:, 0], [0.25, 0.5, 1.0], rtol=1e-6)
    np.testing.assert_allclose(adv[:, 0], [0.15, 0.3, 0.7], rtol=1e-6)
    # lambda 0: one-step TD errors; a done step never bootstraps from the next value
    adv0, _ = gae(r, v, jnp.array([[False], [True], [True]]), jnp.array([9.0]), 0.5, 0.0)
    np.testing.assert_allclose(adv0[:, 0], [0.0 + 0.5 * 0.2 - 0.1, -0.2, 1.0 - 0.3], rtol=1e-6)


def test_gae_bootstraps_from_last_value():
    adv, ret = gae(jnp.zeros((2, 1)), jnp.zeros((2, 1)), jnp.zeros((2, 1), bool), jnp.array([1.0]), 0.9, 0.5)
    np.testing.assert_allclose(ret[:, 0], [0.9 * 0.5 * 0.9, 0.9], rtol=1e-6)


@pytest.mark.parametrize("bad", [dict(n_envs=0), dict(gamma=1.5), dict(lr=0.0), dict(updates_per_chunk=-1)])
def test_bad_config_names_the_field(bad):
    with pytest.raises(ValueError, match="A2CConfig." + next(iter(bad))):
        A2CConfig(**bad)


def _small():
    sampler = StartSampler(("KeyCorridorGoal-S3R3",), walkers=8, pool_size=64, size=7)
    return sampler, filled(sampler, jax.random.PRNGKey(0))


def _greedy_vs_random(a2c, params, starts, key, n=128):
    states, slot = a2c.new_episodes(starts, key, n)
    ids = jnp.asarray(a2c.net.skills)[slot]
    learned = jax.vmap(lambda s, o: execute(DYNAMICS, s, o, LearnedPolicy(LIB, a2c.net, params), LIB))(states, ids)
    _, rec = a2c.rollout(a2c.net.init(jax.random.PRNGKey(7)), states, slot, key)  # an untrained, sampled policy
    oracle = jax.vmap(lambda s, o: execute(DYNAMICS, s, o, OraclePolicy(LIB), LIB))(states, ids)
    return learned.success.mean(), rec["reward"].sum(0).mean(), oracle.success.mean()


def test_a2c_learns_on_a_small_room_and_is_deterministic():
    sampler, starts = _small()
    a2c = A2C(A2CConfig(n_envs=16, updates_per_chunk=40), SkillNet(goto_ids(LIB), tau=20), sampler)
    chunk = jax.jit(a2c.chunk)
    init = jax.jit(a2c.init)
    ts, m = chunk(init(jax.random.PRNGKey(1), starts))
    assert int(m["nan_step"]) == -1 and np.isfinite(float(m["loss"]))
    learned, random, oracle = (float(x) for x in jax.jit(lambda p, s, k: _greedy_vs_random(a2c, p, s, k))(
        ts.params, ts.starts, jax.random.PRNGKey(3)))
    assert learned >= random + 0.15, (learned, random, oracle)
    assert learned >= 0.8 * oracle, (learned, random, oracle)
    ts2, _ = chunk(init(jax.random.PRNGKey(1), starts))  # same seed, same parameters
    jax.tree.map(lambda a, b: np.testing.assert_array_equal(np.asarray(a), np.asarray(b)), ts.params, ts2.params)
