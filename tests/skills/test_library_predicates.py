"""The skill library as data, and predicates/initiation on hand-built states."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.maze import constants as C
from tests.maze.test_core import room, state_of
from vfs_jax.skills import Skill, default_library, exact_values, index, initiation, oracle

LIB = default_library()
values = jax.jit(lambda s: exact_values(s, LIB))
init = jax.jit(lambda s, k: initiation(s, LIB, k))


def v(state, name):
    return float(values(state)[index(LIB, name)])


def test_default_library_is_the_papers_13():
    assert [s.name for s in LIB] == [
        "GoTo(door)", "GoTo(key)", "GoTo(box)", "GoTo(ball)", "GoTo(goal)", "Pickup(key)", "Pickup(box)",
        "Pickup(ball)", "Drop(key)", "Drop(box)", "Drop(ball)", "OpenDoor", "UnlockDoor",
    ]
    assert all(s.tau == 50 for s in LIB)


def test_bad_skills_fail_fast():
    with pytest.raises(ValueError, match="kind"):
        Skill("x", "teleport", C.KEY)
    with pytest.raises(ValueError, match="obj"):
        Skill("x", "goto", C.WALL)
    with pytest.raises(ValueError, match="tau"):
        Skill("x", "goto", C.KEY, tau=0)
    with pytest.raises(ValueError, match="GoTo\\(door\\)"):
        index(LIB, "GoTo(lava)")


def test_pickup_needs_the_object_in_front_and_empty_hands():
    g = room(6, 5)
    g[2, 1] = (C.KEY, C.RED, 0)
    s = state_of(g)
    assert v(s, "Pickup(key)") == pytest.approx(0.99)  # one step
    assert v(s, "Pickup(ball)") == 0.0
    assert v(state_of(g, carrying=(C.BALL, C.BLUE)), "Pickup(key)") == 0.0
    assert v(state_of(g, d=1), "Pickup(key)") == 0.0  # not facing it: Pickup does not walk
    assert v(state_of(room(), carrying=(C.KEY, C.RED)), "Pickup(key)") == 1.0  # already carried
    assert bool(init(s, index(LIB, "Pickup(key)")))
    assert not bool(init(state_of(room(), carrying=(C.KEY, C.RED)), index(LIB, "Pickup(key)")))


def test_goto_counts_turns_and_moves():
    g = room(6, 5)
    g[4, 1] = (C.BALL, C.GREEN, 0)
    # facing right at (1, 1): forward twice to (3, 1), then the ball is in front
    assert v(state_of(g), "GoTo(ball)") == pytest.approx(0.99**2)
    # facing left: two turns first
    assert v(state_of(g, d=2), "GoTo(ball)") == pytest.approx(0.99**4)
    assert v(state_of(g, pos=(3, 1)), "GoTo(ball)") == 1.0
    assert v(state_of(g), "GoTo(key)") == 0.0


def test_goto_door_only_targets_doors_the_agent_can_open():
    g = room(7, 5)
    g[3, 1] = (C.DOOR, C.RED, C.LOCKED)
    assert v(state_of(g), "GoTo(door)") == 0.0
    assert v(state_of(g, carrying=(C.KEY, C.BLUE)), "GoTo(door)") == 0.0
    assert v(state_of(g, carrying=(C.KEY, C.RED)), "GoTo(door)") == pytest.approx(0.99)
    g[3, 1] = (C.DOOR, C.RED, C.OPEN)
    assert v(state_of(g), "GoTo(door)") == 0.0


def test_goto_goal_steps_onto_it():
    g = room(6, 5)
    g[3, 1] = (C.GOAL, C.GREEN, 0)
    assert v(state_of(g), "GoTo(goal)") == pytest.approx(0.99**2)  # forward, then onto the goal


def test_open_and_unlock():
    g = room()
    g[2, 1] = (C.DOOR, C.RED, C.CLOSED)
    assert v(state_of(g), "OpenDoor") == pytest.approx(0.99)
    assert v(state_of(g), "UnlockDoor") == 0.0
    g[2, 1] = (C.DOOR, C.RED, C.LOCKED)
    assert v(state_of(g), "OpenDoor") == 0.0
    assert v(state_of(g, carrying=(C.KEY, C.RED)), "UnlockDoor") == pytest.approx(0.99)
    assert v(state_of(g, carrying=(C.KEY, C.GREEN)), "UnlockDoor") == 0.0
    g[2, 1] = (C.DOOR, C.RED, C.OPEN)
    assert v(state_of(g), "OpenDoor") == 1.0 and v(state_of(g), "UnlockDoor") == 1.0


def test_drop_walks_to_a_free_cell_away_from_doors():
    g = room(7, 5)
    s = state_of(g, carrying=(C.KEY, C.RED))
    assert v(s, "Drop(key)") == pytest.approx(0.99)  # the cell in front is free
    assert v(s, "Drop(ball)") == 0.0
    assert v(state_of(g), "Drop(key)") == 0.0  # nothing carried
    g[3, 1] = (C.DOOR, C.RED, C.OPEN)  # the cell in front now touches a door
    s = state_of(g, carrying=(C.KEY, C.RED))
    assert v(s, "Drop(key)") == pytest.approx(0.99**2)  # turn right to face (1, 2), then drop
    g2 = room()
    g2[2, 1] = (C.KEY, C.RED, 0)
    assert v(state_of(g2), "Drop(key)") == 1.0  # the key lies in front, hands empty


def test_horizon_cuts_values_to_zero():
    g = room(30, 3)
    g[28, 1] = (C.BALL, C.GREEN, 0)
    short = (Skill("GoTo(ball)", "goto", C.BALL, tau=10),)
    assert float(exact_values(state_of(g), short)[0]) == 0.0
    assert float(exact_values(state_of(g), (Skill("GoTo(ball)", "goto", C.BALL, tau=30),))[0]) == pytest.approx(
        0.99**26)


def test_success_predicates():
    g = room()
    g[2, 1] = (C.BALL, C.BLUE, 0)
    s = state_of(g)
    suc = lambda kind, obj, st: bool(oracle.success(st, jnp.int32(oracle.KINDS.index(kind)), jnp.int32(obj)))
    assert suc("goto", C.BALL, s) and not suc("goto", C.KEY, s)
    assert suc("drop", C.BALL, s) and not suc("drop", C.BALL, state_of(g, carrying=(C.KEY, C.RED)))
    assert suc("pickup", C.KEY, state_of(room(), carrying=(C.KEY, C.RED)))
    np.testing.assert_equal(np.asarray(values(s)).dtype, np.float32)
