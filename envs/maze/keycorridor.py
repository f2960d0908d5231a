"""KeyCorridor layouts: MiniGrid's `RoomGrid` + `KeyCorridorEnv._gen_grid` reproduced under `jit`.

A 3-column grid of rooms: the middle column is a hallway, a locked door leads to the ball in the right
column, its key lies in a random left room, and `connect_all` adds random closed doors until every room
is reachable (its rejection loop becomes at most one uniform pick per wall; see `_connect_all`).
With `goal=True` (KeyCorridorGoal) the ball is replaced by the goal square, drawn from the same random
numbers, so the task ends on stepping onto it as MultiRoom's does (for the paper's KC -> MR transfer).
"""

import jax
import jax.numpy as jnp
import numpy as np

from envs.maze import constants as C
from envs.maze.sampling import choose_cell, choose_index, place_mask, randint, set_cell
from envs.maze.state import State, empty_grid, make_state

NUM_COLS = 3


def _edges(rows: int, cols: int):
    """Static endpoints (flat room ids) of the horizontal then vertical walls between rooms."""
    h = [(j * cols + i, j * cols + i + 1) for j in range(rows) for i in range(cols - 1)]
    v = [(j * cols + i, (j + 1) * cols + i) for j in range(rows - 1) for i in range(cols)]
    return np.array(h + v, np.int32)


def _reach(conn, ends, n_rooms, start):
    """bool[n_rooms]: rooms reachable from `start` through connected edges (doors, removed walls)."""
    adj = jnp.zeros((n_rooms, n_rooms), bool).at[ends[:, 0], ends[:, 1]].set(conn).at[ends[:, 1], ends[:, 0]].set(conn)
    adj = adj | jnp.eye(n_rooms, dtype=bool)
    reach = jnp.zeros(n_rooms, bool).at[start].set(True)
    return jax.lax.fori_loop(0, n_rooms, lambda _, r: jnp.any(adj & r[None, :], axis=1), reach)


def _connect_all(key, conn, locked, start, rows, cols):
    """MiniGrid's `connect_all`. Its loop draws (room, wall) uniformly and skips invalid draws; every
    valid wall is drawn from either side, so each accepted door is uniform over the valid walls. One
    uniform pick among valid walls per addition reproduces that exactly in at most #walls steps.
    Returns which walls got a new door and the door colours."""
    ends = jnp.asarray(_edges(rows, cols))
    flat_locked = locked.reshape(-1)
    n_edges = ends.shape[0]

    def add(i, c):
        conn, new, colors = c
        k_e, k_c = jax.random.split(jax.random.fold_in(key, i))
        done = jnp.all(_reach(conn, ends, rows * cols, start))
        valid = ~conn & ~flat_locked[ends[:, 0]] & ~flat_locked[ends[:, 1]]
        e = choose_index(k_e, valid)
        put = ~done & jnp.any(valid)
        pick = (jnp.arange(n_edges) == e) & put
        return conn | pick, new | pick, jnp.where(pick, randint(k_c, 0, C.NUM_COLORS), colors)

    init = (conn, jnp.zeros(n_edges, bool), jnp.zeros(n_edges, jnp.int32))
    _, new, colors = jax.lax.fori_loop(0, n_edges, add, init)
    return new, colors


def generate(key, *, room_size: int, num_rows: int, max_steps: int | None = None, goal: bool = False) -> State:
    """A KeyCorridor layout with MiniGrid's distribution (`goal`: the goal square where the ball would be)."""
    rs, rows, cols = room_size, num_rows, NUM_COLS
    step = rs - 1
    width, height = step * cols + 1, step * rows + 1
    max_steps = 30 * rs**2 if max_steps is None else max_steps
    ks = jax.random.split(key, 10)

    xs = jnp.arange(width)[:, None]
    ys = jnp.arange(height)[None, :]
    walls = (xs % step == 0) | (ys % step == 0)
    grid = jnp.where(walls[..., None], jnp.array([C.WALL, C.GREY, 0], jnp.uint8), empty_grid(width, height))

    # door positions on each shared wall (RoomGrid draws one per wall)
    h_off = jax.random.randint(ks[0], (rows, cols - 1), 1, rs - 1)
    v_off = jax.random.randint(ks[1], (rows - 1, cols), 1, rs - 1)
    h_pos = jnp.stack(
        [jnp.broadcast_to((jnp.arange(cols - 1) + 1) * step, (rows, cols - 1)),
         jnp.arange(rows)[:, None] * step + h_off], -1)
    v_pos = jnp.stack(
        [jnp.arange(cols)[None, :] * step + v_off,
         jnp.broadcast_to((jnp.arange(rows - 1)[:, None] + 1) * step, (rows - 1, cols))], -1)
    center = jnp.array([(cols // 2) * step + rs // 2, (rows // 2) * step + rs // 2], jnp.int32)

    # the middle column becomes a hallway
    hall = (xs > step) & (xs < 2 * step) & (ys % step == 0) & (ys > 0) & (ys < height - 1)
    grid = jnp.where(hall[..., None], jnp.array([C.EMPTY, 0, 0], jnp.uint8), grid)
    h_conn = jnp.zeros((rows, cols - 1), bool)
    v_conn = jnp.zeros((rows - 1, cols), bool).at[:, 1].set(True)

    # a locked door into a random right-column room, the ball behind it, its key on the left
    room_idx = randint(ks[2], 0, rows)
    door_color = randint(ks[3], 0, C.NUM_COLORS)
    grid = set_cell(grid, h_pos[room_idx, 1], C.DOOR, door_color, C.LOCKED)
    h_conn = h_conn.at[room_idx, 1].set(True)
    locked = jnp.zeros((rows, cols), bool).at[room_idx, 2].set(True)

    def room_top(i, j):
        return jnp.stack([i * step, j * step])

    size = (rs, rs)
    ball_color = randint(ks[4], 0, C.NUM_COLORS)
    ball = choose_cell(ks[5], place_mask(grid, room_top(2, room_idx), size, center, reject_near=center))
    grid = set_cell(grid, ball, C.GOAL, C.GREEN) if goal else set_cell(grid, ball, C.BALL, ball_color)
    key_room = randint(ks[6], 0, rows)
    key_pos = choose_cell(ks[7], place_mask(grid, room_top(0, key_room), size, center, reject_near=center))
    grid = set_cell(grid, key_pos, C.KEY, door_color)

    # agent in the middle room, re-drawn until it faces an empty cell or a wall
    free = place_mask(grid, room_top(1, rows // 2), size)
    dirs = jnp.asarray(C.DIR_TO_VEC)
    fx = jnp.clip(xs[..., None] + dirs[:, 0], 0, width - 1)
    fy = jnp.clip(ys[..., None] + dirs[:, 1], 0, height - 1)
    front = grid[fx, fy, 0]
    ok = free[..., None] & ((front == C.EMPTY) | (front == C.WALL))
    flat = choose_index(ks[8], ok.reshape(-1))
    agent = jnp.stack([flat // (height * 4), (flat // 4) % height]).astype(jnp.int32)
    agent_dir = (flat % 4).astype(jnp.int32)

    start = (agent[1] // step) * cols + agent[0] // step
    conn = jnp.concatenate([h_conn.reshape(-1), v_conn.reshape(-1)])
    new, colors = _connect_all(ks[9], conn, locked, start, rows, cols)
    n_h = rows * (cols - 1)
    hn, vn = new[:n_h].reshape(rows, cols - 1), new[n_h:].reshape(rows - 1, cols)
    hc, vc = colors[:n_h].reshape(rows, cols - 1), colors[n_h:].reshape(rows - 1, cols)
    door = lambda c: jnp.stack([jnp.full_like(c, C.DOOR), c, jnp.full_like(c, C.CLOSED)], -1).astype(jnp.uint8)
    grid = grid.at[h_pos[..., 0], h_pos[..., 1]].set(
        jnp.where(hn[..., None], door(hc), grid[h_pos[..., 0], h_pos[..., 1]]))
    grid = grid.at[v_pos[..., 0], v_pos[..., 1]].set(
        jnp.where(vn[..., None], door(vc), grid[v_pos[..., 0], v_pos[..., 1]]))
    target = jnp.zeros(2, jnp.int32) if goal else jnp.stack([jnp.int32(C.BALL), ball_color])
    return make_state(grid, agent, agent_dir, max_steps, target=target)
