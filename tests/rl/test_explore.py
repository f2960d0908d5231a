"""Exploration: the linear schedule, per-env epsilon, and the random skill after a no-op (by hand, and inside the
DDQN's step at epsilon 0: random after a no-op, greedy otherwise)."""

import jax
import jax.numpy as jnp
import numpy as np

import envs.maze as M
from vfs_jax.repr import OracleCritics
from vfs_jax.rl import explore
from vfs_jax.rl.ddqn import DDQNConfig, Trainer, epsilon, hparams
from vfs_jax.skills import OraclePolicy, default_library

LIB = default_library()


def test_schedule_falls_linearly_then_stays():
    its = jnp.array([0, 250, 500, 1000, 5000])
    np.testing.assert_allclose(explore.schedule(its, 1000, 1.0, 0.05), [1.0, 0.7625, 0.525, 0.05, 0.05], rtol=1e-6)


def test_epsilon_is_one_after_a_no_op_only_with_the_rule():
    hp, noop = hparams(eps_decay_iters=100), jnp.array([True, False, True])
    ruled = epsilon(DDQNConfig(explore_noop=True), hp, jnp.int32(400), noop)
    np.testing.assert_allclose(ruled, [1.0, 0.05, 1.0], rtol=1e-6)
    np.testing.assert_allclose(epsilon(DDQNConfig(), hp, jnp.int32(400), noop), 0.05, rtol=1e-6)


def test_eps_greedy_with_one_epsilon_per_env_explores_at_each_rate():
    n, k, draws = 4, 13, 4000
    q = jnp.tile(jnp.arange(k, dtype=jnp.float32), (n, 1))  # greedy: the last skill everywhere
    eps = jnp.array([0.0, 0.1, 0.5, 1.0])
    keys = jax.random.split(jax.random.PRNGKey(0), draws)
    a = np.asarray(jax.vmap(lambda key: explore.eps_greedy(*jax.random.split(key), q, eps))(keys))
    off_greedy = (a != k - 1).mean(0)  # a random pick lands on the greedy skill 1 / k of the time
    np.testing.assert_allclose(off_greedy, np.asarray(eps) * (1 - 1 / k), atol=0.03)
    assert off_greedy[0] == 0.0


def _greedy_steps(explore_noop=True, steps=12):
    """Epsilon 0 throughout; per step: the action each env took, the greedy one, and the no-op flag before it."""
    cfg = DDQNConfig(n_envs=16, iters_per_chunk=1, buffer_size=1024, batch_size=16, learning_starts=10**6,
                     hidden=(32, 32, 32), eps_start=0.0, eps_end=0.0, explore_noop=explore_noop)
    tr = Trainer(cfg, M.make("MultiRoom-N2-S4"), OracleCritics(LIB), OraclePolicy(LIB), LIB)
    hp = hparams()
    ts = tr.init(jax.random.PRNGKey(3), hp)
    step = jax.jit(lambda t: tr.iteration(t, hp)[0])
    taken, greedy, flags = [], [], []
    for _ in range(steps):
        greedy.append(np.asarray(tr.q_values(ts.params, ts.x)).argmax(-1))
        flags.append(np.asarray(ts.noop))
        pos = int(ts.buffer.pos[0])
        ts = step(ts)
        taken.append(np.asarray(ts.buffer.data["a"][0, pos:pos + cfg.n_envs]))
    return np.array(taken), np.array(greedy), np.array(flags)


def test_after_a_no_op_the_next_skill_is_random_and_otherwise_greedy():
    taken, greedy, flags = _greedy_steps()
    assert flags.sum() >= 20  # the untrained greedy skill is often a no-op: the rule had work to do
    np.testing.assert_array_equal(taken[~flags], greedy[~flags])  # no no-op before: greedy (epsilon is 0)
    assert (taken[flags] != greedy[flags]).mean() > 0.5  # random draws: off the greedy skill 12 times in 13
