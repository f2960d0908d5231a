"""Whole-grid helpers shared by the BFS oracles: shifted views and the cell in front of every pose."""

import jax
import jax.numpy as jnp

from envs.maze import constants as C


def shift(a: jax.Array, dx: int, dy: int, fill) -> jax.Array:
    """b[x, y] = a[x + dx, y + dy] over the first two axes, `fill` outside the grid."""
    w, h = a.shape[:2]
    p = jnp.pad(a, ((1, 1), (1, 1)) + ((0, 0),) * (a.ndim - 2), constant_values=fill)
    return jax.lax.dynamic_slice(p, (1 + dx, 1 + dy) + (0,) * (a.ndim - 2), a.shape)


def per_direction(a: jax.Array, fill) -> jax.Array:
    """[W, H, 4, ...]: for each pose (x, y, dir), `a` at the cell the pose faces."""
    return jnp.stack([shift(a, int(dx), int(dy), fill) for dx, dy in C.DIR_TO_VEC], axis=2)


def front_cells(grid: jax.Array) -> jax.Array:
    """uint8[W, H, 4, 3]: the encoded cell in front of every pose; outside the grid reads as a wall."""
    wall = jnp.array([C.WALL, C.GREY, 0], jnp.uint8)
    outside = jnp.pad(jnp.zeros(grid.shape[:2], bool), 1, constant_values=True)
    cells = jnp.where(outside[..., None], wall, jnp.pad(grid, ((1, 1), (1, 1), (0, 0))))
    return jnp.stack(
        [jax.lax.dynamic_slice(cells, (1 + int(dx), 1 + int(dy), 0), grid.shape) for dx, dy in C.DIR_TO_VEC], axis=2
    )
