"""Public maze API details: overridable max_steps, batch-shape checks, from_minigrid, docstrings."""

import dataclasses
import inspect

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from envs.maze import gym as maze_gym
from tests.marks import ci_cases


def test_replaced_max_steps_takes_effect_everywhere():
    env = dataclasses.replace(M.make("MultiRoom-N2-S4"), max_steps=10)
    assert int(env.reset(jax.random.PRNGKey(0)).max_steps) == 10
    assert np.all(np.asarray(env.reset_batch(jax.random.PRNGKey(0), 3).max_steps) == 10)
    ar = M.AutoReset.for_batch(env, 4)
    s = ar.reset(jax.random.PRNGKey(1), 4)
    assert np.all(np.asarray(s.env_state.max_steps) == 10) and np.all(np.asarray(s.pool.max_steps) == 10)
    step = jax.jit(ar.step)
    for _ in range(10):
        s, ts = step(s, jnp.full(4, 6, jnp.int32))
    assert bool(ts.truncated.all())  # truncated at 10, not at MultiRoom-N2-S4's 40
    with pytest.raises(ValueError, match="max_steps"):
        dataclasses.replace(M.make("MultiRoom-N6"), max_steps=0)


def test_batched_step_checks_the_action_shape():
    env = M.make("MultiRoom-N2-S4")
    ar = M.AutoReset.for_batch(env, 4)
    s = ar.reset(jax.random.PRNGKey(0), 4)
    with pytest.raises(ValueError, match=r"actions must have shape \(4,\)"):
        ar.step(s, jnp.zeros(3, jnp.int32))
    with pytest.raises(ValueError, match=r"done must have shape \(4,\)"):
        ar.restart(s, s.env_state, jnp.zeros(5, bool))


def test_from_minigrid_on_a_fresh_env_says_reset_first():
    mg = M.make_minigrid("MultiRoom-N2-S4")
    with pytest.raises(ValueError, match=r"call env.reset\(\) first"):
        M.from_minigrid(mg)
    mg.reset(seed=0)
    assert M.from_minigrid(mg).grid.shape == (25, 25, 3)


def test_public_front_ends_have_docstrings():
    from vfs_jax.skills import SkillResult

    for obj in (M.AutoReset, M.AutoReset.step, M.AutoReset.restart, M.AutoResetTimestep, SkillResult,
                SkillResult.done, maze_gym.MazeGymEnv.reset, maze_gym.MazeGymEnv.step, maze_gym.MazeVectorEnv,
                M.Env.step, M.Env.reset):
        assert inspect.getdoc(obj), f"{obj} has no docstring"
    assert "terminated" in inspect.getdoc(SkillResult) and "truncated" in inspect.getdoc(SkillResult)
    assert "1.9" in inspect.getdoc(M.Env.step)  # the in-jit action rule is documented


@pytest.mark.parametrize("name", ci_cases(M.NAMES, [n for n in M.NAMES if n not in (
    "KeyCorridor-S6R3", "KeyCorridorGoal-S3R3", "KeyCorridorGoal-S6R3")]))  # CI: KeyCorridor-S3R3 for that family
def test_objects_are_the_object_types_the_generator_places(name):
    """`Env.objects` (a task's skills derive from it): exactly the object types found over 64 layouts."""
    from envs.maze import constants as C

    env = M.make(name)
    grid = np.asarray(env.reset_batch(jax.random.PRNGKey(3), 64).grid[..., 0])
    found = {int(t) for t in np.unique(grid)} & {C.DOOR, C.KEY, C.BALL, C.BOX, C.GOAL, C.LAVA}
    assert found == set(env.objects), (name, found, env.objects)
