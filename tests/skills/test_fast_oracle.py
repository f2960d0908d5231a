"""The fast oracle (one bit-packed forward BFS per Z(s), one reverse BFS per execution) against the
first oracle (`vfs_jax.skills.reference`): identical values, gates, actions and executions."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from envs.maze import constants as C
from tests.marks import ci_cases
from tests.maze.test_core import room, state_of
from tests.skills.test_oracle_executor import _layouts
from vfs_jax.skills import OraclePolicy, default_library, exact_values, execute, initiation, oracle, posebits
from vfs_jax.skills import reference as R

LIB = default_library()
TASKS = M.PAPER_TASKS + ("KeyCorridorGoal-S6R3",)


def _mid_task_states(name, n=48):
    """Random mid-task states: short and long random walks, some with every door opened."""
    parts = [_layouts(name, n // 3, steps=s, seed=i, open_doors=i == 2) for i, s in enumerate((10, 40, 25))]
    return jax.tree.map(lambda *x: jnp.concatenate(x), *parts)


@pytest.mark.parametrize("name", ci_cases(TASKS, ("MultiRoom-N2-S4", "KeyCorridor-S3R3")))  # CI: one of each family
def test_values_gates_and_actions_equal_the_reference(name):
    states = _mid_task_states(name)
    fast = np.asarray(jax.jit(jax.vmap(lambda s: exact_values(s, LIB)))(states))
    ref = np.asarray(jax.jit(jax.vmap(lambda s: R.exact_values(s, LIB)))(states))
    np.testing.assert_array_equal(fast, ref)
    assert ((fast > 0) & (fast < 1)).sum() >= 30, "too few runnable skills to compare"

    p = oracle.library_arrays(LIB)
    rounds = int(p["tau"].max())

    def per_skill(s, k):
        kind, obj, final = (oracle.param(p, f, k) for f in ("kind", "obj", "final"))
        fast_a = oracle.oracle_action(s, oracle.policy_layers(s, kind, obj, rounds), final)
        ref_a = R.oracle_action(s, R.distance_map(s, kind, obj, rounds), final)
        return fast_a, ref_a, initiation(s, LIB, k), R.skill_steps(s, p, k)[1]

    ids = jnp.arange(len(LIB))
    fa, ra, fg, rg = jax.jit(jax.vmap(lambda s: jax.vmap(lambda k: per_skill(s, k))(ids)))(states)
    np.testing.assert_array_equal(np.asarray(fg), np.asarray(rg))
    runnable = np.asarray(rg)
    np.testing.assert_array_equal(np.asarray(fa)[runnable], np.asarray(ra)[runnable])


@pytest.mark.parametrize("name", ci_cases(["MultiRoom-N6", "KeyCorridor-S6R3"], ("KeyCorridor-S6R3",)))
def test_executions_equal_the_reference(name):
    env = M.make(name)
    states = _mid_task_states(name, 24)
    ids = jnp.arange(len(LIB))

    def run(policy):
        return jax.jit(jax.vmap(lambda s: jax.vmap(lambda k: execute(env, s, k, policy, LIB))(ids)))(states)

    fast, ref = run(OraclePolicy(LIB)), run(R.ReferencePolicy(LIB))
    for a, b in zip(jax.tree.leaves(fast), jax.tree.leaves(ref), strict=True):
        np.testing.assert_array_equal(a, b)
    assert int(fast.ran.sum()) >= 18 and int(fast.steps.max()) >= 10


def test_pose_sets_pack_and_step():
    rng = np.random.default_rng(0)
    mask = rng.random((7, 5, 4)) < 0.3
    words = posebits.pack(jnp.asarray(mask))
    assert words.shape == (4, 5) and words.dtype == jnp.uint32
    got = np.array([[[bool(posebits.contains(words, jnp.array([x, y]), d)) for d in range(4)] for y in range(5)]
                    for x in range(7)])
    np.testing.assert_array_equal(got, mask)
    # one pose at (2, 2) facing right in an open 5x5 room: turn either way, or step to (3, 2)
    g = room()
    passable = posebits.pack(jnp.asarray(oracle.nav_passable(jnp.asarray(g))))
    v = posebits.single(5, 5, jnp.array([2, 2]), 0)
    nxt = posebits.successors(v, passable)
    members = {(x, y, d) for x in range(5) for y in range(5) for d in range(4)
               if bool(posebits.contains(nxt, jnp.array([x, y]), d))}
    assert members == {(2, 2, 0), (2, 2, 1), (2, 2, 3), (3, 2, 0)}
    back = posebits.predecessors(posebits.single(5, 5, jnp.array([3, 2]), 0), passable, 5)
    members = {(x, y, d) for x in range(5) for y in range(5) for d in range(4)
               if bool(posebits.contains(back, jnp.array([x, y]), d))}
    assert members == {(3, 2, 0), (3, 2, 1), (3, 2, 3), (2, 2, 0)}
    with pytest.raises(ValueError, match="32"):
        posebits.pack(jnp.zeros((33, 4, 4), bool))


def test_hand_built_step_counts():
    g = room(7, 5)
    g[5, 1] = (C.BALL, C.BLUE, 0)
    s = state_of(g, pos=(1, 3), d=0)  # ball at (5, 1): walk to (5, 2)... facing up: 4 + 1 turn + 1 = 6 actions
    z = np.asarray(exact_values(s, LIB))
    want = R.exact_values(s, LIB)
    np.testing.assert_array_equal(z, np.asarray(want))
    k = [sk.name for sk in LIB].index("GoTo(ball)")
    assert z[k] == pytest.approx(0.99 ** 6)
