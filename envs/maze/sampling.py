"""Random primitives shared by the layout generators, matching MiniGrid's distributions."""

import jax
import jax.numpy as jnp

from envs.maze import constants as C


def randint(key, low, high) -> jax.Array:
    """MiniGrid's `_rand_int(low, high)`: uniform on [low, high), bounds may be traced."""
    return jax.random.randint(key, (), low, high, dtype=jnp.int32)


def bits_to_int(bits: jax.Array, low, high) -> jax.Array:
    """Uniform integers on [low, high) from uint32 random bits (modulo bias below 2**-24 for the
    ranges used here), so a generator draws all its randomness in one call instead of many splits."""
    span = jnp.maximum(jnp.asarray(high, jnp.int32) - low, 1).astype(jnp.uint32)
    return jnp.asarray(low, jnp.int32) + (bits % span).astype(jnp.int32)


def rect_mask(width: int, height: int, top, size) -> jax.Array:
    """bool[W, H]: the cells MiniGrid's `place_obj(top, size)` draws from (top clipped at 0)."""
    top = jnp.maximum(jnp.asarray(top, jnp.int32), 0)
    size = jnp.asarray(size, jnp.int32)
    xs = jnp.arange(width)[:, None]
    ys = jnp.arange(height)[None, :]
    return (xs >= top[0]) & (xs < top[0] + size[0]) & (ys >= top[1]) & (ys < top[1] + size[1])


def choose_cell(key, mask: jax.Array) -> jax.Array:
    """Uniform cell among `mask` (MiniGrid's rejection sampling has this exact distribution): one
    random rank among the valid cells, located with a cumulative sum."""
    idx = choose_index(key, mask.reshape(-1))
    return jnp.stack([idx // mask.shape[1], idx % mask.shape[1]]).astype(jnp.int32)


def choose_index(key, mask: jax.Array) -> jax.Array:
    """Uniform index among the True entries of a 1-D mask."""
    counts = jnp.cumsum(mask.astype(jnp.int32))
    rank = randint(key, 0, jnp.maximum(counts[-1], 1))
    return jnp.argmax(counts > rank).astype(jnp.int32)


def place_mask(grid, top, size, agent_pos=None, reject_near=None) -> jax.Array:
    """Valid cells for `place_obj`: empty, in the rectangle, not the agent, not within 1 of `reject_near`."""
    w, h = grid.shape[0], grid.shape[1]
    mask = rect_mask(w, h, top, size) & (grid[..., 0] == C.EMPTY)
    xs = jnp.arange(w)[:, None]
    ys = jnp.arange(h)[None, :]
    if agent_pos is not None:
        mask &= ~((xs == agent_pos[0]) & (ys == agent_pos[1]))
    if reject_near is not None:
        mask &= (jnp.abs(xs - reject_near[0]) + jnp.abs(ys - reject_near[1])) >= 2
    return mask


def set_cell(grid, pos, obj_type, color=0, state=0):
    cell = jnp.stack([jnp.asarray(v).astype(jnp.uint8) for v in (obj_type, color, state)])
    return grid.at[pos[0], pos[1]].set(cell)


def wall_rect_mask(width: int, height: int, top, size) -> jax.Array:
    """bool[W, H]: the border of a rectangle (MiniGrid's `wall_rect`), clipped to the grid."""
    top = jnp.asarray(top, jnp.int32)
    size = jnp.asarray(size, jnp.int32)
    xs = jnp.arange(width)[:, None]
    ys = jnp.arange(height)[None, :]
    x1, y1 = top[0] + size[0] - 1, top[1] + size[1] - 1
    inside = (xs >= top[0]) & (xs <= x1) & (ys >= top[1]) & (ys <= y1)
    border = (xs == top[0]) | (xs == x1) | (ys == top[1]) | (ys == y1)
    return inside & border
