"""MultiRoom layouts: MiniGrid's `MultiRoomEnv._gen_grid` reproduced under `jit`.

MiniGrid's recursive `_placeRoom` is a linear chain (each level tries up to 8 exits and stops at the
first room that fits; a dead end ends the chain), restarted from a fresh random entry until one chain
holds `numRooms` rooms. Here each restart is drawn in parallel `chains_per_round` at a time and the
first complete chain is kept, which has the same distribution as MiniGrid's sequential restarts.
"""

import jax
import jax.numpy as jnp

from envs.maze import constants as C
from envs.maze.sampling import choose_cell, place_mask, randint, set_cell, wall_rect_mask
from envs.maze.state import State, empty_grid, make_state

MIN_ROOM_SIZE = 4
EXIT_TRIES = 8


def _first_room(key, width, height, max_size):
    k1, k2, k3, k4 = jax.random.split(key, 4)
    entry = jnp.stack([randint(k1, 0, width - 2), randint(k2, 0, width - 2)])
    size = jnp.stack([randint(k3, MIN_ROOM_SIZE, max_size + 1), randint(k4, MIN_ROOM_SIZE, max_size + 1)])
    ok = (entry[0] + size[0] <= width) & (entry[1] + size[1] < height)
    return entry, size, entry, ok


def _try_next_room(key, prev_top, prev_size, entry_wall, tops, sizes, depth, width, height, max_size):
    """One of MiniGrid's 8 tries: pick an exit door on the previous room, then a room behind it."""
    ks = jax.random.split(key, 6)
    w = randint(ks[0], 0, 3)
    exit_wall = w + (w >= entry_wall)  # uniform over the three walls other than the entry wall
    next_entry = (exit_wall + 2) % 4
    tx, ty = prev_top[0], prev_top[1]
    sx, sy = prev_size[0], prev_size[1]
    off_y = randint(ks[1], 1, sy - 1)
    off_x = randint(ks[1], 1, sx - 1)
    ex = jnp.select([exit_wall == 0, exit_wall == 1, exit_wall == 2], [tx + sx - 1, tx + off_x, tx], tx + off_x)
    ey = jnp.select([exit_wall == 0, exit_wall == 1, exit_wall == 2], [ty + off_y, ty + sy - 1, ty + off_y], ty)
    nsx = randint(ks[2], MIN_ROOM_SIZE, max_size + 1)
    nsy = randint(ks[3], MIN_ROOM_SIZE, max_size + 1)
    ry = randint(ks[4], ey - nsy + 2, ey)
    rx = randint(ks[5], ex - nsx + 2, ex)
    top_x = jnp.select([next_entry == 0, next_entry == 1, next_entry == 2], [ex - nsx + 1, rx, ex], rx)
    top_y = jnp.select([next_entry == 0, next_entry == 1, next_entry == 2], [ry, ey - nsy + 1, ry], ey)
    ok = (top_x >= 0) & (top_y >= 0) & (top_x + nsx <= width) & (top_y + nsy < height)
    # MiniGrid checks every earlier room except the one being left (`roomList[:-1]`)
    non_overlap = (
        (top_x + nsx < tops[:, 0])
        | (tops[:, 0] + sizes[:, 0] <= top_x)
        | (top_y + nsy < tops[:, 1])
        | (tops[:, 1] + sizes[:, 1] <= top_y)
    )
    earlier = jnp.arange(tops.shape[0]) < depth - 1
    ok &= jnp.all(non_overlap | ~earlier)
    return ok, jnp.stack([top_x, top_y]), jnp.stack([nsx, nsy]), jnp.stack([ex, ey]), next_entry


def _chain(key, num_rooms, max_rooms, width, height, max_size):
    """One restart of MiniGrid's recursive placement: (length, tops, sizes, entry door positions)."""
    k0, key = jax.random.split(key)
    top0, size0, entry0, ok0 = _first_room(k0, width, height, max_size)
    tops = jnp.zeros((max_rooms, 2), jnp.int32).at[0].set(top0)
    sizes = jnp.zeros((max_rooms, 2), jnp.int32).at[0].set(size0)
    entries = jnp.zeros((max_rooms, 2), jnp.int32).at[0].set(entry0)
    length = ok0.astype(jnp.int32)

    def level(carry, xs):
        length, tops, sizes, entries, entry_wall = carry
        depth, k = xs
        alive = (length == depth) & (depth < num_rooms)
        tries = jax.vmap(
            lambda kk: _try_next_room(
                kk, tops[depth - 1], sizes[depth - 1], entry_wall, tops, sizes, depth, width, height, max_size
            )
        )(jax.random.split(k, EXIT_TRIES))
        oks, ntops, nsizes, nentries, nwalls = tries
        first = jnp.argmax(oks)
        place = alive & jnp.any(oks)
        tops = jnp.where(place, tops.at[depth].set(ntops[first]), tops)
        sizes = jnp.where(place, sizes.at[depth].set(nsizes[first]), sizes)
        entries = jnp.where(place, entries.at[depth].set(nentries[first]), entries)
        entry_wall = jnp.where(place, nwalls[first], entry_wall)
        length = jnp.where(place, depth + 1, length)
        return (length, tops, sizes, entries, entry_wall), None

    depths = jnp.arange(1, max_rooms)
    keys = jax.random.split(key, max_rooms - 1)
    (length, tops, sizes, entries, _), _ = jax.lax.scan(
        level, (length, tops, sizes, entries, jnp.int32(2)), (depths, keys)
    )
    return length, tops, sizes, entries


def generate(
    key,
    *,
    min_rooms: int,
    max_rooms: int,
    max_size: int,
    width: int = 25,
    height: int = 25,
    max_steps: int | None = None,
    chains_per_round: int = 8,
    max_rounds: int = 4096,
) -> State:
    """A MultiRoom layout with MiniGrid's distribution (see module docstring)."""
    max_steps = max_rooms * 20 if max_steps is None else max_steps
    k_n, k_loop, k_col, k_agent, k_dir, k_goal = jax.random.split(key, 6)
    num_rooms = randint(k_n, min_rooms, max_rooms + 1)
    chain = jax.vmap(lambda k: _chain(k, num_rooms, max_rooms, width, height, max_size))

    def cond(c):
        i, found, *_ = c
        return ~found & (i < max_rounds)

    def body(c):
        i, _, k, length, tops, sizes, entries = c
        k, sub = jax.random.split(k)
        lens, ts, ss, es = chain(jax.random.split(sub, chains_per_round))
        full = lens == num_rooms
        j = jnp.argmax(full)
        return i + 1, jnp.any(full), k, lens[j], ts[j], ss[j], es[j]

    z = jnp.zeros((max_rooms, 2), jnp.int32)
    init = (jnp.int32(0), jnp.bool_(False), k_loop, jnp.int32(0), z, z, z)
    _, _, _, length, tops, sizes, entries = jax.lax.while_loop(cond, body, init)

    room_ids = jnp.arange(max_rooms)
    walls = jax.vmap(lambda t, s: wall_rect_mask(width, height, t, s))(tops, sizes)
    walls = jnp.any(walls & (room_ids < length)[:, None, None], axis=0)
    grid = empty_grid(width, height)
    grid = jnp.where(walls[..., None], jnp.array([C.WALL, C.GREY, 0], jnp.uint8), grid)

    # each door's colour differs from the previous door's: uniform over the other five
    def pick_color(prev, k):
        c = jnp.where(prev < 0, randint(k, 0, C.NUM_COLORS), (prev + 1 + randint(k, 0, C.NUM_COLORS - 1)) % 6)
        return c, c

    _, colors = jax.lax.scan(pick_color, jnp.int32(-1), jax.random.split(k_col, max_rooms - 1))

    def put_door(i, g):
        door = set_cell(g, entries[i], C.DOOR, colors[i - 1], C.CLOSED)
        return jnp.where(i < length, door, g)

    grid = jax.lax.fori_loop(1, max_rooms, put_door, grid)

    agent = choose_cell(k_agent, place_mask(grid, tops[0], sizes[0]))
    agent_dir = randint(k_dir, 0, 4)
    last = jnp.maximum(length - 1, 0)
    goal = choose_cell(k_goal, place_mask(grid, tops[last], sizes[last], agent_pos=agent))
    grid = set_cell(grid, goal, C.GOAL, C.GREEN)
    return make_state(grid, agent, agent_dir, max_steps)
