"""MiniGrid's low-level dynamics and fully observable encoding as pure, jittable functions.

`step` follows `MiniGridEnv.step` line by line (plus KeyCorridor's pickup-the-target rule). An action
outside 0..6 (MiniGrid raises `ValueError`) is treated like `done`: nothing changes but the step count.
A step taken after termination keeps applying the same rules, as MiniGrid's `step` does.
"""

import jax
import jax.numpy as jnp

from envs.maze import constants as C
from envs.maze.state import State, Timestep

_DIRS = jnp.asarray(C.DIR_TO_VEC)


def front_pos(state: State) -> jax.Array:
    """The cell the agent faces, clipped into the grid (MiniGrid's grids are walled, so it never clips)."""
    pos = state.agent_pos + _DIRS[state.agent_dir]
    hi = jnp.array([state.grid.shape[0] - 1, state.grid.shape[1] - 1], jnp.int32)
    return jnp.clip(pos, 0, hi)


def can_overlap(cell: jax.Array) -> jax.Array:
    """MiniGrid's `fwd_cell is None or fwd_cell.can_overlap()` for an encoded cell."""
    t = cell[..., 0]
    open_door = (t == C.DOOR) & (cell[..., 2] == C.OPEN)
    return (t == C.EMPTY) | (t == C.GOAL) | (t == C.FLOOR) | (t == C.LAVA) | open_door


def can_pickup(cell: jax.Array) -> jax.Array:
    t = cell[..., 0]
    return (t == C.KEY) | (t == C.BALL) | (t == C.BOX)


def step(state: State, action: jax.Array) -> Timestep:
    """One MiniGrid step. Returns the new state with reward, terminated and truncated."""
    action = jnp.asarray(action, jnp.int32)
    step_count = state.step_count + 1
    fwd = front_pos(state)
    cell = state.grid[fwd[0], fwd[1]]
    ctype, ccolor, cstate = cell[0], cell[1], cell[2]
    carried_type = state.carrying[0]
    nothing_carried = carried_type == 0

    # left / right
    new_dir = jnp.where(action == C.LEFT, (state.agent_dir + 3) % 4, state.agent_dir)
    new_dir = jnp.where(action == C.RIGHT, (state.agent_dir + 1) % 4, new_dir)

    # forward
    is_fwd = action == C.FORWARD
    new_pos = jnp.where(is_fwd & can_overlap(cell), fwd, state.agent_pos)
    reached_goal = is_fwd & (ctype == C.GOAL)
    hit_lava = is_fwd & (ctype == C.LAVA)

    # pickup
    picked = (action == C.PICKUP) & can_pickup(cell) & nothing_carried
    new_carrying = jnp.where(picked, cell[:2], state.carrying)

    # drop: only onto a `None` cell
    dropped = (action == C.DROP) & (ctype == C.EMPTY) & ~nothing_carried
    new_carrying = jnp.where(dropped, jnp.zeros(2, jnp.uint8), new_carrying)

    # toggle: doors (a locked one opens only with a carried key of its colour) and boxes
    is_toggle = action == C.TOGGLE
    is_door = ctype == C.DOOR
    has_key = (carried_type == C.KEY) & (state.carrying[1] == ccolor)
    unlock = is_toggle & is_door & (cstate == C.LOCKED) & has_key
    flip = is_toggle & is_door & (cstate != C.LOCKED)
    door_state = jnp.where(unlock, C.OPEN, jnp.where(flip, jnp.where(cstate == C.OPEN, C.CLOSED, C.OPEN), cstate))
    open_box = is_toggle & (ctype == C.BOX)

    empty_cell = jnp.array([C.EMPTY, 0, 0], jnp.uint8)
    new_cell = jnp.where(picked | open_box, empty_cell, cell)
    new_cell = jnp.where(dropped, jnp.concatenate([state.carrying, jnp.zeros(1, jnp.uint8)]), new_cell)
    new_cell = new_cell.at[2].set(jnp.where(is_door, door_state, new_cell[2]).astype(jnp.uint8))
    grid = state.grid.at[fwd[0], fwd[1]].set(new_cell)

    # KeyCorridor: `pickup` while carrying the target object ends the episode with the success reward
    got_target = (action == C.PICKUP) & (state.target[0] != 0) & jnp.all(new_carrying == state.target)

    terminated = reached_goal | hit_lava | got_target
    success = reached_goal | got_target
    reward = jnp.where(success, 1.0 - 0.9 * (step_count / state.max_steps), 0.0).astype(jnp.float32)
    truncated = step_count >= state.max_steps

    new_state = state.replace(
        grid=grid, agent_pos=new_pos, agent_dir=new_dir, carrying=new_carrying, step_count=step_count
    )
    return Timestep(state=new_state, reward=reward, terminated=terminated, truncated=truncated)


def observe(state: State) -> jax.Array:
    """uint8[W, H, 3], identical to MiniGrid's `FullyObsWrapper` image: the agent cell is (10, 0, dir)."""
    agent = jnp.stack([jnp.uint8(C.AGENT), jnp.uint8(C.RED), state.agent_dir.astype(jnp.uint8)])
    return state.grid.at[state.agent_pos[0], state.agent_pos[1]].set(agent)
