"""MultiRoom layouts: MiniGrid's `MultiRoomEnv._gen_grid` reproduced under `jit`.

MiniGrid's recursive `_placeRoom` is a linear chain (each level tries up to 8 exits and stops at the
first room that fits; a dead end ends the chain), restarted from a fresh random entry until one chain
holds `numRooms` rooms. Here each restart is drawn in parallel `chains_per_round` at a time and the
first complete chain is kept, which has the same distribution as MiniGrid's sequential restarts.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from envs.maze import constants as C
from envs.maze.sampling import bits_to_int, choose_cell, place_mask, randint, set_cell, wall_rect_mask
from envs.maze.state import State, empty_grid, make_state

MIN_ROOM_SIZE = 4
EXIT_TRIES = 8


def _first_room(bits, width, height, max_size):
    entry = jnp.stack([bits_to_int(bits[0], 0, width - 2), bits_to_int(bits[1], 0, width - 2)])
    size = jnp.stack([bits_to_int(b, MIN_ROOM_SIZE, max_size + 1) for b in bits[2:4]])
    ok = (entry[0] + size[0] <= width) & (entry[1] + size[1] < height)
    return entry, size, entry, ok


def _try_next_room(bits, prev_top, prev_size, entry_wall, tops, sizes, depth, width, height, max_size):
    """One of MiniGrid's 8 tries: pick an exit door on the previous room, then a room behind it."""
    w = bits_to_int(bits[0], 0, 3)
    exit_wall = w + (w >= entry_wall)  # uniform over the three walls other than the entry wall
    next_entry = (exit_wall + 2) % 4
    tx, ty = prev_top[0], prev_top[1]
    sx, sy = prev_size[0], prev_size[1]
    off_y = bits_to_int(bits[1], 1, sy - 1)
    off_x = bits_to_int(bits[1], 1, sx - 1)
    ex = jnp.select([exit_wall == 0, exit_wall == 1, exit_wall == 2], [tx + sx - 1, tx + off_x, tx], tx + off_x)
    ey = jnp.select([exit_wall == 0, exit_wall == 1, exit_wall == 2], [ty + off_y, ty + sy - 1, ty + off_y], ty)
    nsx = bits_to_int(bits[2], MIN_ROOM_SIZE, max_size + 1)
    nsy = bits_to_int(bits[3], MIN_ROOM_SIZE, max_size + 1)
    ry = bits_to_int(bits[4], ey - nsy + 2, ey)
    rx = bits_to_int(bits[5], ex - nsx + 2, ex)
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
    bits = jax.random.bits(key, (max_rooms, EXIT_TRIES, 6), jnp.uint32)
    top0, size0, entry0, ok0 = _first_room(bits[0, 0], width, height, max_size)
    tops = jnp.zeros((max_rooms, 2), jnp.int32).at[0].set(top0)
    sizes = jnp.zeros((max_rooms, 2), jnp.int32).at[0].set(size0)
    entries = jnp.zeros((max_rooms, 2), jnp.int32).at[0].set(entry0)
    length = ok0.astype(jnp.int32)

    def level(carry, xs):
        length, tops, sizes, entries, entry_wall = carry
        depth, b = xs
        alive = (length == depth) & (depth < num_rooms)
        tries = jax.vmap(
            lambda bb: _try_next_room(
                bb, tops[depth - 1], sizes[depth - 1], entry_wall, tops, sizes, depth, width, height, max_size
            )
        )(b)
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
    (length, tops, sizes, entries, _), _ = jax.lax.scan(
        level, (length, tops, sizes, entries, jnp.int32(2)), (depths, bits[1:])
    )
    return length, tops, sizes, entries


@dataclass(frozen=True)
class MultiRoomConfig:
    min_rooms: int
    max_rooms: int
    max_size: int
    width: int = 25
    height: int = 25
    max_steps: int | None = None
    chains_per_round: int = 4
    max_rounds: int = 4096

    @property
    def steps(self) -> int:
        return self.max_rooms * 20 if self.max_steps is None else self.max_steps

    def chains(self, keys, num_rooms):
        return jax.vmap(lambda k: _chain(k, num_rooms, self.max_rooms, self.width, self.height, self.max_size))(keys)


def _first_full_chain(cfg: MultiRoomConfig, key, num_rooms):
    """MiniGrid's restart loop for one layout: the first chain that holds `num_rooms` rooms."""

    def cond(c):
        return ~c[1] & (c[0] < cfg.max_rounds)

    def body(c):
        i, _, k, *_ = c
        k, sub = jax.random.split(k)
        lens, ts, ss, es = cfg.chains(jax.random.split(sub, cfg.chains_per_round), num_rooms)
        full = lens == num_rooms
        j = jnp.argmax(full)
        return i + 1, jnp.any(full), k, lens[j], ts[j], ss[j], es[j]

    z = jnp.zeros((cfg.max_rooms, 2), jnp.int32)
    init = (jnp.int32(0), jnp.bool_(False), key, jnp.int32(0), z, z, z)
    return jax.lax.while_loop(cond, body, init)[3:]


def _pooled_full_chains(cfg: MultiRoomConfig, key, n: int):
    """n layouts' chains at once (fixed room count): rounds of 2n + 8 i.i.d. chains, the complete ones
    filling the slots in order. The first n complete chains of an i.i.d. sequence are i.i.d. draws of
    MiniGrid's accepted chain, so this matches `_first_full_chain` in distribution at a fraction of the
    work under `vmap` (where every layout would run the slowest layout's number of rounds)."""
    num_rooms = cfg.max_rooms
    per_round = 2 * n + 8
    z = jnp.zeros((n, cfg.max_rooms, 2), jnp.int32)

    def cond(c):
        return (c[1] < n) & (c[0] < cfg.max_rounds)

    def body(c):
        i, found, k, lens, tops, sizes, entries = c
        k, sub = jax.random.split(k)
        ls, ts, ss, es = cfg.chains(jax.random.split(sub, per_round), num_rooms)
        full = ls == num_rooms
        slot = jnp.where(full, found + jnp.cumsum(full) - 1, n)
        slot = jnp.where(slot < n, slot, n)
        put = lambda buf, x: buf.at[slot].set(x, mode="drop")
        return (i + 1, jnp.minimum(n, found + full.sum()), k, put(lens, ls), put(tops, ts), put(sizes, ss),
                put(entries, es))

    init = (jnp.int32(0), jnp.int32(0), key, jnp.zeros(n, jnp.int32), z, z, z)
    return jax.lax.while_loop(cond, body, init)[3:]


def _draw(cfg: MultiRoomConfig, key, length, tops, sizes, entries) -> State:
    """Walls, doors (each colour differs from the previous door's), the agent in the first room and
    the goal in the last, as MiniGrid draws them."""
    w, h, r = cfg.width, cfg.height, cfg.max_rooms
    k_col, k_agent, k_dir, k_goal = jax.random.split(key, 4)
    walls = jax.vmap(lambda t, s: wall_rect_mask(w, h, t, s))(tops, sizes)
    walls = jnp.any(walls & (jnp.arange(r) < length)[:, None, None], axis=0)
    grid = jnp.where(walls[..., None], jnp.array([C.WALL, C.GREY, 0], jnp.uint8), empty_grid(w, h))

    def pick_color(prev, b):
        c = jnp.where(prev < 0, bits_to_int(b, 0, C.NUM_COLORS), (prev + 1 + bits_to_int(b, 0, C.NUM_COLORS - 1)) % 6)
        return c, c

    _, colors = jax.lax.scan(pick_color, jnp.int32(-1), jax.random.bits(k_col, (r - 1,), jnp.uint32))

    def put_door(i, g):
        return jnp.where(i < length, set_cell(g, entries[i], C.DOOR, colors[i - 1], C.CLOSED), g)

    grid = jax.lax.fori_loop(1, r, put_door, grid)
    agent = choose_cell(k_agent, place_mask(grid, tops[0], sizes[0]))
    agent_dir = randint(k_dir, 0, 4)
    last = jnp.maximum(length - 1, 0)
    goal = choose_cell(k_goal, place_mask(grid, tops[last], sizes[last], agent_pos=agent))
    grid = set_cell(grid, goal, C.GOAL, C.GREEN)
    return make_state(grid, agent, agent_dir, cfg.steps)


def generate(key, **config) -> State:
    """One MultiRoom layout with MiniGrid's distribution; `config` are `MultiRoomConfig`'s fields."""
    cfg = MultiRoomConfig(**config)
    k_n, k_loop, k_draw = jax.random.split(key, 3)
    num_rooms = randint(k_n, cfg.min_rooms, cfg.max_rooms + 1)
    return _draw(cfg, k_draw, *_first_full_chain(cfg, k_loop, num_rooms))


def generate_batch(key, n: int, **config) -> State:
    """n layouts, each distributed like `generate`'s; pooled restarts when the room count is fixed."""
    cfg = MultiRoomConfig(**config)
    if cfg.min_rooms != cfg.max_rooms:
        return jax.vmap(lambda k: generate(k, **config))(jax.random.split(key, n))
    k_loop, k_draw = jax.random.split(key)
    chains = _pooled_full_chains(cfg, k_loop, n)
    return jax.vmap(lambda k, *c: _draw(cfg, k, *c))(jax.random.split(k_draw, n), *chains)
