"""MPC on a toy latent system: a grid walker whose skills move one cell; the host loop and the scan agree."""

import jax
import jax.numpy as jnp
import numpy as np

from vfs_jax.mb import mpc
from vfs_jax.mb.planners import PlannerConfig, make_plan

MOVES = jnp.array([[1, 0], [-1, 0], [0, 1], [0, -1], [0, 0]], jnp.float32)  # the last skill waits


def model(params, x, o):
    return x + params[o]


def step(states, skills):
    """The true system: the same moves, skill -1 a no-op; the state is the position itself."""
    move = jnp.where((skills >= 0)[:, None], MOVES[jnp.maximum(skills, 0)], 0.0)
    return states + move, None


def _setup(n=6):
    start = jnp.zeros((n, 2))
    goal = jnp.array([[3, 2], [-2, 3], [0, 0], [3, -2], [-1, -1], [1, 4]], jnp.float32)[:n]
    observe = lambda s: (s, jnp.ones((s.shape[0], MOVES.shape[0]), bool))
    reached = lambda s: jnp.all(s == goal, -1)
    plan = jax.jit(jax.vmap(make_plan(PlannerConfig("cem", candidates=40, horizon=7, iterations=3, cost="sum"), model),
                            in_axes=(None, 0, 0, 0, 0)))
    return start, goal, observe, reached, plan


def test_mpc_reaches_toy_goals_and_scan_matches_host_loop():
    start, goal, observe, reached, plan = _setup()
    key = jax.random.PRNGKey(0)
    eps = mpc.run(plan, MOVES, observe, step, reached, start, goal, key, budget=14)
    assert bool(eps.success.all()), eps.success
    dist = np.abs(np.asarray(goal)).sum(-1)
    np.testing.assert_array_equal(eps.skills_used[2], 0)  # already at its goal: no skill run
    assert np.all(np.asarray(eps.skills_used) >= dist)  # never faster than the Manhattan distance
    assert np.all(np.asarray(eps.skills)[np.arange(14)[:, None] >= np.asarray(eps.skills_used)[None]] == -1)
    end, eps2 = jax.jit(mpc.make_scan(plan, observe, step, reached, 14), static_argnums=())(MOVES, start, goal, key)
    np.testing.assert_array_equal(eps.success, eps2.success)
    np.testing.assert_array_equal(eps.skills, eps2.skills)
    np.testing.assert_allclose(end, goal)
    assert eps.x.shape == (15, 6, 2)


def test_on_step_sees_every_step_after_it():
    start, goal, observe, reached, plan = _setup(3)
    seen = []
    eps = mpc.run(plan, MOVES, observe, step, reached, start, goal, jax.random.PRNGKey(0), budget=6,
                  on_step=lambda t, states, info: seen.append((t, np.asarray(states))))
    assert [t for t, _ in seen] == list(range(6))
    np.testing.assert_allclose(seen[-1][1], np.asarray(eps.x[-1]))  # the states after the last step
    np.testing.assert_allclose(seen[0][1], np.asarray(eps.x[1]))  # observe is the identity here


def test_budget_is_checked():
    start, goal, observe, reached, plan = _setup(2)
    try:
        mpc.run(plan, MOVES, observe, step, reached, start, goal, jax.random.PRNGKey(0), budget=0)
    except ValueError as e:
        assert "budget" in str(e)
    else:
        raise AssertionError("budget 0 accepted")
