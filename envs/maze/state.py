"""The maze state and timestep pytrees (static shapes, uint8 grid in MiniGrid's encode layout)."""

import jax
import jax.numpy as jnp
from flax import struct

from envs.maze import constants as C


@struct.dataclass
class State:
    """One maze. `grid[x, y] = (type, colour, state)` exactly like MiniGrid's `Grid.encode()`.

    `carrying` is the carried object's `(type, colour)`, type 0 meaning nothing is carried.
    `target` is the object whose pickup ends the episode (KeyCorridor), type 0 for none.
    """

    grid: jax.Array  # uint8[W, H, 3]
    agent_pos: jax.Array  # int32[2], (x, y)
    agent_dir: jax.Array  # int32[]
    carrying: jax.Array  # uint8[2]
    step_count: jax.Array  # int32[]
    max_steps: jax.Array  # int32[]
    target: jax.Array  # uint8[2]

    @property
    def width(self) -> int:
        return self.grid.shape[-3]

    @property
    def height(self) -> int:
        return self.grid.shape[-2]


@struct.dataclass
class Timestep:
    """The result of one low-level step: the new state and what MiniGrid's `step` returns with it."""

    state: State
    reward: jax.Array  # float32[]
    terminated: jax.Array  # bool[]
    truncated: jax.Array  # bool[]

    @property
    def done(self) -> jax.Array:
        return self.terminated | self.truncated


def empty_grid(width: int, height: int) -> jax.Array:
    """A grid of MiniGrid's `None` cells, encoded `(empty, 0, 0)`."""
    return jnp.zeros((width, height, 3), jnp.uint8).at[..., 0].set(C.EMPTY)


def make_state(grid, agent_pos, agent_dir, max_steps, target=(0, 0)) -> State:
    """A fresh state (nothing carried, step 0) from a generated layout."""
    return State(
        grid=jnp.asarray(grid, jnp.uint8),
        agent_pos=jnp.asarray(agent_pos, jnp.int32),
        agent_dir=jnp.asarray(agent_dir, jnp.int32),
        carrying=jnp.zeros(2, jnp.uint8),
        step_count=jnp.zeros((), jnp.int32),
        max_steps=jnp.asarray(max_steps, jnp.int32),
        target=jnp.asarray(target, jnp.uint8),
    )
