"""DoorKey and FourRooms layouts (MiniGrid's), kept for apples-to-apples benchmarks against peers."""

import jax
import jax.numpy as jnp

from envs.maze import constants as C
from envs.maze.sampling import choose_cell, place_mask, randint, set_cell, wall_rect_mask
from envs.maze.state import State, empty_grid, make_state

_WALL = jnp.array([C.WALL, C.GREY, 0], jnp.uint8)
_EMPTY = jnp.array([C.EMPTY, 0, 0], jnp.uint8)


def doorkey(key, *, size: int = 8, max_steps: int | None = None) -> State:
    """MiniGrid's DoorKey: a wall splits the room, a locked yellow door, its key on the agent's side."""
    max_steps = 10 * size**2 if max_steps is None else max_steps
    k_split, k_agent, k_dir, k_door, k_key = jax.random.split(key, 5)
    grid = jnp.where(wall_rect_mask(size, size, (0, 0), (size, size))[..., None], _WALL, empty_grid(size, size))
    grid = set_cell(grid, (size - 2, size - 2), C.GOAL, C.GREEN)
    split = randint(k_split, 2, size - 2)
    grid = jnp.where((jnp.arange(size) == split)[:, None, None], _WALL, grid)
    left = jnp.stack([split, jnp.int32(size)])
    agent = choose_cell(k_agent, place_mask(grid, (0, 0), left))
    agent_dir = randint(k_dir, 0, 4)
    grid = set_cell(grid, jnp.stack([split, randint(k_door, 1, size - 2)]), C.DOOR, C.YELLOW, C.LOCKED)
    key_pos = choose_cell(k_key, place_mask(grid, (0, 0), left, agent_pos=agent))
    grid = set_cell(grid, key_pos, C.KEY, C.YELLOW)
    return make_state(grid, agent, agent_dir, max_steps)


def fourrooms(key, *, size: int = 19, max_steps: int = 100) -> State:
    """MiniGrid's FourRooms: four rooms joined by gaps at random places, agent and goal anywhere."""
    ks = jax.random.split(key, 7)
    grid = jnp.where(wall_rect_mask(size, size, (0, 0), (size, size))[..., None], _WALL, empty_grid(size, size))
    half = size // 2
    xs = jnp.arange(size)[:, None]
    ys = jnp.arange(size)[None, :]
    grid = jnp.where(((xs == half) | (ys == half))[..., None], _WALL, grid)
    gaps = [
        (jnp.int32(half), randint(ks[0], 1, half)),  # vertical wall, top half
        (randint(ks[1], 1, half), jnp.int32(half)),  # horizontal wall, left half
        (randint(ks[2], half + 1, 2 * half), jnp.int32(half)),  # horizontal wall, right half
        (jnp.int32(half), randint(ks[3], half + 1, 2 * half)),  # vertical wall, bottom half
    ]
    for gx, gy in gaps:
        grid = grid.at[gx, gy].set(_EMPTY)
    agent = choose_cell(ks[4], place_mask(grid, (0, 0), (size, size)))
    agent_dir = randint(ks[5], 0, 4)
    goal = choose_cell(ks[6], place_mask(grid, (0, 0), (size, size), agent_pos=agent))
    grid = set_cell(grid, goal, C.GOAL, C.GREEN)
    return make_state(grid, agent, agent_dir, max_steps)
