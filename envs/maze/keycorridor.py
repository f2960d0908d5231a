"""KeyCorridor layouts: MiniGrid's `RoomGrid` + `KeyCorridorEnv._gen_grid` reproduced under `jit`.

A 3-column grid of rooms: the middle column is a hallway, a locked door leads to the ball in the right
column, its key lies in a random left room, and `connect_all` adds random closed doors until every room
is reachable (its rejection loop is a bounded `while_loop`, at most MiniGrid's 5000 iterations).
"""

import jax
import jax.numpy as jnp

from envs.maze import constants as C
from envs.maze.sampling import choose_cell, place_mask, randint, set_cell
from envs.maze.state import State, empty_grid, make_state

NUM_COLS = 3
CONNECT_MAX_ITERS = 5000


def _reach(h_conn, v_conn, start_j, start_i):
    """bool[rows, cols]: rooms reachable from the start room through doors or removed walls."""
    rows, cols = v_conn.shape[0] + 1, h_conn.shape[1] + 1
    reach = jnp.zeros((rows, cols), bool).at[start_j, start_i].set(True)

    def grow(_, r):
        r = r.at[:, 1:].set(r[:, 1:] | (r[:, :-1] & h_conn))
        r = r.at[:, :-1].set(r[:, :-1] | (r[:, 1:] & h_conn))
        r = r.at[1:, :].set(r[1:, :] | (r[:-1, :] & v_conn))
        r = r.at[:-1, :].set(r[:-1, :] | (r[1:, :] & v_conn))
        return r

    return jax.lax.fori_loop(0, rows * cols, grow, reach)


def _connect_all(key, h_conn, v_conn, locked, start_j, start_i):
    """MiniGrid's `connect_all`: returns the connectivity and which edges got a new door, and its colour."""
    rows, cols = locked.shape
    h_new = jnp.zeros_like(h_conn)
    v_new = jnp.zeros_like(v_conn)
    h_col = jnp.zeros(h_conn.shape, jnp.int32)
    v_col = jnp.zeros(v_conn.shape, jnp.int32)

    def cond(c):
        it, _, h, v, *_ = c
        return (it <= CONNECT_MAX_ITERS) & ~jnp.all(_reach(h, v, start_j, start_i))

    def body(c):
        it, k, h, v, hn, vn, hc, vc = c
        k, ki, kj, kk, kc = jax.random.split(k, 5)
        i, j, d = randint(ki, 0, cols), randint(kj, 0, rows), randint(kk, 0, 4)
        color = randint(kc, 0, C.NUM_COLORS)
        horiz = (d == 0) | (d == 2)
        ei = jnp.where(d == 2, i - 1, i)  # edge index: horizontal edge (j, ei) joins (ei, j) and (ei+1, j)
        ej = jnp.where(d == 3, j - 1, j)  # vertical edge (ej, i) joins (i, ej) and (i, ej+1)
        ni = i + jnp.where(d == 0, 1, 0) - jnp.where(d == 2, 1, 0)
        nj = j + jnp.where(d == 1, 1, 0) - jnp.where(d == 3, 1, 0)
        exists = (ni >= 0) & (ni < cols) & (nj >= 0) & (nj < rows)
        eic = jnp.clip(ei, 0, cols - 2)
        ejc = jnp.clip(ej, 0, rows - 2)
        already = jnp.where(horiz, h[jnp.clip(j, 0, rows - 1), eic], v[ejc, jnp.clip(i, 0, cols - 1)])
        nic, njc = jnp.clip(ni, 0, cols - 1), jnp.clip(nj, 0, rows - 1)
        add = exists & ~already & ~locked[j, i] & ~locked[njc, nic]
        add_h, add_v = add & horiz, add & ~horiz
        h = h.at[j, eic].set(h[j, eic] | add_h)
        hn = hn.at[j, eic].set(hn[j, eic] | add_h)
        hc = hc.at[j, eic].set(jnp.where(add_h, color, hc[j, eic]))
        v = v.at[ejc, i].set(v[ejc, i] | add_v)
        vn = vn.at[ejc, i].set(vn[ejc, i] | add_v)
        vc = vc.at[ejc, i].set(jnp.where(add_v, color, vc[ejc, i]))
        return it + 1, k, h, v, hn, vn, hc, vc

    init = (jnp.int32(0), key, h_conn, v_conn, h_new, v_new, h_col, v_col)
    _, _, h, v, hn, vn, hc, vc = jax.lax.while_loop(cond, body, init)
    return hn, vn, hc, vc


def generate(key, *, room_size: int, num_rows: int, max_steps: int | None = None) -> State:
    """A KeyCorridor layout with MiniGrid's distribution."""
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
    grid = set_cell(grid, ball, C.BALL, ball_color)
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
    logits = jnp.where(ok.reshape(-1), 0.0, -jnp.inf)
    flat = jax.random.categorical(ks[8], logits)
    agent = jnp.stack([flat // (height * 4), (flat // 4) % height]).astype(jnp.int32)
    agent_dir = (flat % 4).astype(jnp.int32)

    start_i, start_j = agent[0] // step, agent[1] // step
    hn, vn, hc, vc = _connect_all(ks[9], h_conn, v_conn, locked, start_j, start_i)
    door = lambda c: jnp.stack([jnp.full_like(c, C.DOOR), c, jnp.full_like(c, C.CLOSED)], -1).astype(jnp.uint8)
    grid = grid.at[h_pos[..., 0], h_pos[..., 1]].set(
        jnp.where(hn[..., None], door(hc), grid[h_pos[..., 0], h_pos[..., 1]]))
    grid = grid.at[v_pos[..., 0], v_pos[..., 1]].set(
        jnp.where(vn[..., None], door(vc), grid[v_pos[..., 0], v_pos[..., 1]]))
    return make_state(grid, agent, agent_dir, max_steps, target=jnp.stack([jnp.int32(C.BALL), ball_color]))
