"""Evaluation episodes: a greedy policy stuck on a no-op repeats it to the end of the budget, while with the
no-op rule (`after_noop`, as in training with `DDQNConfig.explore_noop`) it draws another skill; SPL and the
Wilson interval by hand."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from vfs_jax.repr import OracleCritics
from vfs_jax.rl import evaluate as E
from vfs_jax.rl.ddqn import DDQNConfig, Trainer
from vfs_jax.skills import OraclePolicy, default_library, index

LIB = default_library()


def test_a_greedy_no_op_loops_to_the_budget_and_the_rule_breaks_it():
    env = M.make("MultiRoom-N2-S4")
    tr = Trainer(DDQNConfig(n_envs=8, hidden=(8,)), env, OracleCritics(LIB), OraclePolicy(LIB), LIB)
    params = tr.qnet.init(jax.random.PRNGKey(0), jnp.zeros(len(LIB)))
    params = jax.tree.map(jnp.zeros_like, params)  # Q is its output bias: the same greedy skill everywhere
    stuck = index(LIB, "Pickup(ball)")  # MultiRoom holds no ball: a one-step no-op in every state
    params["params"]["Dense_1"]["bias"] = params["params"]["Dense_1"]["bias"].at[stuck].set(1.0)
    layouts = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(1), 16))
    run = jax.jit(lambda rule: E.episodes(tr, params, layouts, jax.random.PRNGKey(2), 0.0, after_noop=rule))
    plain, ruled = run(jnp.bool_(False)), run(jnp.bool_(True))
    assert run._cache_size() == 1  # the rule is traced: one compiled evaluation serves both
    assert not plain["success"].any()
    np.testing.assert_array_equal(plain["skills"], env.max_steps)  # every decision the same no-op, one step each
    np.testing.assert_array_equal(plain["steps"], env.max_steps)
    np.testing.assert_array_equal(plain["last_skill"], stuck)  # what every failed episode ended on
    summary = E.summarize(plain["success"].reshape(2, 8), plain["steps"].reshape(2, 8), plain["skills"].reshape(2, 8),
                          np.full((2, 8), 5), plain["last_skill"].reshape(2, 8), [s.name for s in LIB])
    assert summary["per_seed"] == [0.0, 0.0] and summary["failed_last_skill"] == {"Pickup(ball)": 16}
    assert (ruled["steps"] > ruled["skills"]).mean() >= 0.5  # other skills ran (a walk costs more than one step)
    assert ruled["success"].any()  # greedy no-op, random skill, greedy no-op, ...: some MR2 episodes get solved


def test_summarize_by_hand():
    s = E.summarize(np.array([1, 0, 1, 1]), np.array([10, 50, 8, 20]), np.array([3, 9, 2, 4]), np.array([8, 8, 8, 10]))
    assert s["success"] == 0.75 and s["n"] == 4 and s["mean_skills"] == 4.5
    assert s["spl"] == pytest.approx((0.8 + 0 + 1.0 + 0.5) / 4)
    assert "per_seed" not in s and "failed_last_skill" not in s  # flat arrays, no skills: neither
    two = E.summarize(np.array([[1, 0], [1, 1]]), np.full((2, 2), 9), np.full((2, 2), 3), np.full((2, 2), 9),
                      np.array([[4, 2], [0, 1]]), [f"s{i}" for i in range(5)])
    assert two["per_seed"] == [0.5, 1.0] and two["failed_last_skill"] == {"s2": 1}  # only the failure counts
    lo, hi = E.wilson(3, 4)
    assert lo == pytest.approx(0.3006, abs=1e-3) and hi == pytest.approx(0.9544, abs=1e-3)
