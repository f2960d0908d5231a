"""Hand-built cases for every rule of the step function, each with the outcome worked out by hand."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from envs.maze import constants as C
from envs.maze.state import empty_grid, make_state


def room(width=5, height=5):
    """A walled width x height room, agent at (1, 1) facing right."""
    g = np.asarray(empty_grid(width, height)).copy()
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = (C.WALL, C.GREY, 0)
    return g


def state_of(grid, pos=(1, 1), d=0, carrying=(0, 0), max_steps=10, target=(0, 0)):
    s = make_state(jnp.asarray(grid), pos, d, max_steps, target)
    return s.replace(carrying=jnp.asarray(carrying, jnp.uint8))


step = jax.jit(M.step)


def test_turning():
    s = state_of(room())
    assert int(step(s, C.LEFT).state.agent_dir) == 3
    assert int(step(s, C.RIGHT).state.agent_dir) == 1
    s3 = s.replace(agent_dir=jnp.int32(3))
    assert int(step(s3, C.RIGHT).state.agent_dir) == 0


@pytest.mark.parametrize(
    "cell,moves",
    [
        ((C.EMPTY, 0, 0), True), ((C.WALL, C.GREY, 0), False), ((C.DOOR, C.RED, C.CLOSED), False),
        ((C.DOOR, C.RED, C.LOCKED), False), ((C.DOOR, C.RED, C.OPEN), True), ((C.KEY, C.RED, 0), False),
        ((C.BALL, C.BLUE, 0), False), ((C.BOX, C.GREEN, 0), False), ((C.GOAL, C.GREEN, 0), True),
        ((C.FLOOR, C.BLUE, 0), True), ((C.LAVA, 0, 0), True),
    ],
)
def test_forward_blocking(cell, moves):
    g = room()
    g[2, 1] = cell
    ts = step(state_of(g), C.FORWARD)
    assert tuple(np.asarray(ts.state.agent_pos)) == ((2, 1) if moves else (1, 1))
    assert bool(ts.terminated) == (cell[0] in (C.GOAL, C.LAVA))


def test_goal_reward_formula():
    g = room()
    g[2, 1] = (C.GOAL, C.GREEN, 0)
    s = state_of(g, max_steps=10).replace(step_count=jnp.int32(3))
    ts = step(s, C.FORWARD)
    assert abs(float(ts.reward) - (1 - 0.9 * 4 / 10)) < 1e-6
    assert bool(ts.terminated) and not bool(ts.truncated)


def test_truncation_at_max_steps():
    s = state_of(room(), max_steps=2)
    ts = step(s, C.LEFT)
    assert not bool(ts.truncated)
    ts = step(ts.state, C.LEFT)
    assert bool(ts.truncated) and not bool(ts.terminated) and float(ts.reward) == 0.0


def test_toggle_doors():
    g = room()
    g[2, 1] = (C.DOOR, C.RED, C.CLOSED)
    s1 = step(state_of(g), C.TOGGLE).state
    assert tuple(np.asarray(s1.grid[2, 1])) == (C.DOOR, C.RED, C.OPEN)
    s2 = step(s1, C.TOGGLE).state
    assert tuple(np.asarray(s2.grid[2, 1])) == (C.DOOR, C.RED, C.CLOSED)


def test_locked_door_needs_key_of_its_colour():
    g = room()
    g[2, 1] = (C.DOOR, C.RED, C.LOCKED)
    cases = [((0, 0), False), ((C.KEY, C.BLUE), False), ((C.BALL, C.RED), False), ((C.KEY, C.RED), True)]
    for carrying, opens in cases:
        s = step(state_of(g, carrying=carrying), C.TOGGLE).state
        assert tuple(np.asarray(s.grid[2, 1])) == (C.DOOR, C.RED, C.OPEN if opens else C.LOCKED)
        assert tuple(np.asarray(s.carrying)) == carrying  # the key is kept, as in MiniGrid


def test_pickup_and_drop():
    g = room()
    g[2, 1] = (C.KEY, C.PURPLE, 0)
    s = step(state_of(g), C.PICKUP).state
    assert tuple(np.asarray(s.carrying)) == (C.KEY, C.PURPLE)
    assert tuple(np.asarray(s.grid[2, 1])) == (C.EMPTY, 0, 0)
    # nothing else can be picked up while carrying
    g2 = np.asarray(s.grid).copy()
    g2[2, 1] = (C.BALL, C.BLUE, 0)
    s2 = step(s.replace(grid=jnp.asarray(g2)), C.PICKUP).state
    assert tuple(np.asarray(s2.carrying)) == (C.KEY, C.PURPLE)
    # drop only onto an empty cell
    s3 = step(s2, C.DROP).state
    assert tuple(np.asarray(s3.carrying)) == (C.KEY, C.PURPLE)
    s4 = step(s, C.DROP).state
    assert tuple(np.asarray(s4.carrying)) == (0, 0)
    assert tuple(np.asarray(s4.grid[2, 1])) == (C.KEY, C.PURPLE, 0)
    # walls and doors cannot be picked up
    g5 = room()
    g5[2, 1] = (C.DOOR, C.RED, C.CLOSED)
    assert tuple(np.asarray(step(state_of(g5), C.PICKUP).state.carrying)) == (0, 0)


def test_empty_box_toggles_away():
    g = room()
    g[2, 1] = (C.BOX, C.GREEN, 0)
    s = step(state_of(g), C.TOGGLE).state
    assert tuple(np.asarray(s.grid[2, 1])) == (C.EMPTY, 0, 0)


def test_keycorridor_target_pickup_terminates():
    g = room()
    g[2, 1] = (C.BALL, C.BLUE, 0)
    ts = step(state_of(g, target=(C.BALL, C.BLUE), max_steps=20), C.PICKUP)
    assert bool(ts.terminated) and abs(float(ts.reward) - (1 - 0.9 / 20)) < 1e-6
    # another ball colour is not the target
    ts2 = step(state_of(g, target=(C.BALL, C.RED), max_steps=20), C.PICKUP)
    assert not bool(ts2.terminated) and float(ts2.reward) == 0.0
    # MiniGrid checks `carrying == obj` after every pickup action, even a failed one
    ts3 = step(state_of(room(), carrying=(C.BALL, C.BLUE), target=(C.BALL, C.BLUE)), C.PICKUP)
    assert bool(ts3.terminated)


@pytest.mark.parametrize("action", [7, 100, -1])
def test_out_of_range_action_is_a_noop(action):
    g = room()
    g[2, 1] = (C.DOOR, C.RED, C.CLOSED)
    s = state_of(g)
    ts, ref = step(s, action), step(s, C.DONE)
    assert int(ts.state.step_count) == 1
    for a, b in zip(jax.tree.leaves(ts), jax.tree.leaves(ref), strict=False):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ts.state.grid, s.grid)


def test_observe_marks_agent():
    s = state_of(room(), pos=(2, 3), d=2)
    o = np.asarray(M.observe(s))
    assert tuple(o[2, 3]) == (C.AGENT, C.RED, 2)
    assert o.shape == (5, 5, 3) and o.dtype == np.uint8


def test_unknown_name_lists_valid_ones():
    with pytest.raises(ValueError, match="MultiRoom-N6"):
        M.make("MultiRoom-N7")
