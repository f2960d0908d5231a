"""The executor's rules for learned skills, absent objects, invalid ids and episode-end flags."""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from envs.maze import constants as C
from tests.maze.test_core import room, state_of
from vfs_jax.skills import OraclePolicy, Skill, default_library, execute, index, oracle, posebits

LIB = default_library()
ENV = M.make("MultiRoom-N2-S4")


@dataclass(frozen=True)
class AlwaysLeft:
    """A 'learned' policy for every skill: no oracle gate, always turns left."""

    k: int

    @property
    def gated(self):
        return (False,) * self.k

    def begin(self, state, skill):
        return ()

    def act(self, ctx, state, skill):
        return jnp.int32(C.LEFT)


def _forbid_oracle(monkeypatch):
    def boom(*_, **__):
        raise AssertionError("a learned skill's execution called the oracle")

    for mod, names in ((oracle, ("analyse", "skill_steps", "policy_layers", "exact_values")),
                       (posebits, ("first_hits", "distance_layers"))):
        for n in names:
            monkeypatch.setattr(mod, n, boom)


def _ball_room():
    g = room(9, 5)
    g[6, 2] = (C.BALL, C.BLUE, 0)
    return state_of(g, pos=(1, 2), d=0, max_steps=200)


def test_learned_skill_runs_tau_steps_without_the_oracle(monkeypatch):
    _forbid_oracle(monkeypatch)
    s = _ball_room()
    k = index(LIB, "GoTo(ball)")
    r = jax.jit(lambda s: execute(ENV, s, k, AlwaysLeft(len(LIB)), LIB))(s)
    assert int(r.steps) == 50 and bool(r.ran) and not bool(r.success) and not bool(r.done)
    assert int(r.state.agent_dir) == (0 - 50) % 4  # it turned left 50 times
    np.testing.assert_array_equal(r.state.agent_pos, s.agent_pos)


def test_learned_skill_absent_object_and_already_done_are_one_step_noops(monkeypatch):
    _forbid_oracle(monkeypatch)
    s = _ball_room()
    run = jax.jit(lambda s, k: execute(ENV, s, k, AlwaysLeft(len(LIB)), LIB))
    r = run(s, index(LIB, "GoTo(box)"))  # no box anywhere
    assert int(r.steps) == 1 and not bool(r.ran) and not bool(r.success)
    np.testing.assert_array_equal(r.state.grid, s.grid)
    assert int(r.state.agent_dir) == int(s.agent_dir)
    facing = s.replace(agent_pos=jnp.array([5, 2], jnp.int32))  # already facing the ball
    r = run(facing, index(LIB, "GoTo(ball)"))
    assert int(r.steps) == 1 and not bool(r.ran) and bool(r.success)


def test_oracle_gate_keeps_given_skills_from_running():
    s = _ball_room()
    r = execute(ENV, s, index(LIB, "Pickup(ball)"), OraclePolicy(LIB), LIB)  # not facing it: cannot run
    assert int(r.steps) == 1 and not bool(r.ran)
    r = execute(ENV, s, index(LIB, "GoTo(ball)"), OraclePolicy(LIB), LIB)
    assert bool(r.ran) and bool(r.success) and int(r.steps) == 4


@pytest.mark.parametrize("skill", [13, -1, 99])
def test_out_of_range_ids_are_noops_in_jit_and_errors_outside(skill):
    s = _ball_room()
    r = jax.jit(lambda s, k: execute(ENV, s, k, OraclePolicy(LIB), LIB))(s, jnp.int32(skill))
    assert int(r.steps) == 1 and not bool(r.success) and not bool(r.ran)
    np.testing.assert_array_equal(r.state.grid, s.grid)
    np.testing.assert_array_equal(r.state.agent_pos, s.agent_pos)
    with pytest.raises(ValueError, match=r"skill id must be in \[0, 13\)"):
        execute(ENV, s, skill, OraclePolicy(LIB), LIB)


def test_small_library_does_not_run_another_skill():
    two = (Skill("GoTo(ball)", "goto", C.BALL), Skill("GoTo(key)", "goto", C.KEY))
    g = room(9, 5)
    g[3, 2] = (C.KEY, C.RED, 0)
    s = state_of(g, pos=(1, 2), d=0, max_steps=100)
    r = jax.jit(lambda s, k: execute(ENV, s, k, OraclePolicy(two), two))(s, jnp.int32(5))
    assert int(r.steps) == 1 and not bool(r.success)  # before: clamped to id 1, ran GoTo(key), "succeeded"


def _goal_room(max_steps):
    g = room(7, 3)
    g[5, 1] = (C.GOAL, C.GREEN, 0)
    return state_of(g, pos=(1, 1), d=0, max_steps=max_steps)  # goal 4 forwards away


def test_terminated_and_truncated_on_hand_built_cases():
    k = index(LIB, "GoTo(goal)")
    run = jax.jit(lambda s: execute(ENV, s, k, OraclePolicy(LIB), LIB))
    r = run(_goal_room(100))
    assert int(r.steps) == 4 and bool(r.terminated) and not bool(r.truncated) and float(r.reward) > 0
    r = run(_goal_room(4))  # reached on the last allowed step: both flags, as MiniGrid reports
    assert int(r.steps) == 4 and bool(r.terminated) and bool(r.truncated)
    r = run(_goal_room(2))  # the budget ends the walk: truncated only, so a learner may bootstrap
    assert int(r.steps) == 2 and not bool(r.terminated) and bool(r.truncated) and bool(r.done)
    r = execute(ENV, _ball_room(), index(LIB, "GoTo(ball)"), OraclePolicy(LIB), LIB)
    assert not bool(r.terminated) and not bool(r.truncated)
