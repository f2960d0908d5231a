"""Breadth-first search over grid cells in JAX: distances and the solvability oracle for layouts."""

import jax
import jax.numpy as jnp

from envs.maze import constants as C
from envs.maze.state import State

UNREACHED = jnp.iinfo(jnp.int32).max


def cell_distances(passable: jax.Array, start: jax.Array) -> jax.Array:
    """int32[W, H]: 4-connected BFS distance from `start` through `passable` cells (UNREACHED if none)."""
    w, h = passable.shape
    dist = jnp.full((w, h), UNREACHED, jnp.int32).at[start[0], start[1]].set(0)

    def neighbours_min(d):
        big = jnp.full((1, h), UNREACHED, jnp.int32)
        bigc = jnp.full((w, 1), UNREACHED, jnp.int32)
        m = jnp.minimum(jnp.concatenate([big, d[:-1]], 0), jnp.concatenate([d[1:], big], 0))
        m = jnp.minimum(m, jnp.minimum(jnp.concatenate([bigc, d[:, :-1]], 1), jnp.concatenate([d[:, 1:], bigc], 1)))
        return m

    def body(c):
        d, _ = c
        m = neighbours_min(d)
        nd = jnp.where(passable & (m < UNREACHED), jnp.minimum(d, m + 1), d)
        return nd, jnp.any(nd != d)

    dist, _ = jax.lax.while_loop(lambda c: c[1], body, (dist, jnp.bool_(True)))
    return dist


def is_solvable(state: State) -> jax.Array:
    """Whether the goal (or the target object) can be reached: doors open, locked doors only once a
    key of their colour is reachable, pickable objects can be moved out of the way."""
    g = state.grid
    t, col, st = g[..., 0], g[..., 1], g[..., 2]
    base = (t != C.WALL) & (t != C.LAVA) & ~((t == C.DOOR) & (st == C.LOCKED))
    goal = jnp.where(state.target[0] != 0, (t == state.target[0]) & (col == state.target[1]), t == C.GOAL)
    carried = state.carrying[0] == C.KEY

    def unlock_round(_, passable):
        reach = cell_distances(passable, state.agent_pos) < UNREACHED
        keys = jnp.zeros(C.NUM_COLORS, bool).at[col.reshape(-1)].max(((t == C.KEY) & reach).reshape(-1))
        keys = keys.at[state.carrying[1]].max(carried)
        return passable | ((t == C.DOOR) & (st == C.LOCKED) & keys[col])

    passable = jax.lax.fori_loop(0, C.NUM_COLORS, unlock_round, base)
    return jnp.any(goal & (cell_distances(passable, state.agent_pos) < UNREACHED))
