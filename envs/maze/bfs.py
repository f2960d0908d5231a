"""Breadth-first search over grid cells in JAX: distances and the solvability oracle for layouts."""

import jax
import jax.numpy as jnp

from envs.maze import constants as C
from envs.maze.grid import front_cells, shift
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


def _pose_costs(grid, init, passable, closed_door):
    """int32[W, H, 4]: fewest low-level actions to each pose from the `init` costs, on a static grid.
    Moving into a closed door costs 2 (toggle, then forward); locked doors count as walls."""
    dirs = C.DIR_TO_VEC
    enter = jnp.where(passable, 1, jnp.where(closed_door, 2, UNREACHED))

    def body(c):
        cost, _ = c
        # arriving at (x, y) facing d comes from the pose one step behind, (x - dx, y - dy)
        moved = jnp.stack([shift(cost[..., i], -int(dx), -int(dy), UNREACHED) for i, (dx, dy) in enumerate(dirs)], 2)
        moved = jnp.where((moved < UNREACHED) & (enter < UNREACHED)[..., None], moved + enter[..., None], UNREACHED)
        turned = jnp.minimum(jnp.roll(cost, 1, axis=2), jnp.roll(cost, -1, axis=2))
        turned = jnp.where(turned < UNREACHED, turned + 1, UNREACHED)
        new = jnp.minimum(cost, jnp.minimum(moved, turned))
        return new, jnp.any(new != cost)

    return jax.lax.while_loop(lambda c: c[1], body, (init, jnp.bool_(True)))[0]


def _facing(grid, pred):
    """bool[W, H, 4]: poses whose front cell satisfies `pred(cell)`."""
    return pred(front_cells(grid))


PLANS = ("goal", "key_door_goal", "key_door_ball")


def optimal_steps(state: State, plan: str) -> jax.Array:
    """BFS-optimal low-level actions to finish the task from `state` (the SPL reference).

    `plan` names the subgoal sequence: "goal" (MultiRoom, FourRooms: reach the goal), "key_door_goal"
    (DoorKey: key, unlock, goal), "key_door_ball" (KeyCorridor: key, unlock, drop the key, pick up the
    ball). Each phase is a pose BFS seeded with the previous phase's costs. Exact for "goal" where no
    door is crossed twice; for the others a door crossed again after it was opened is charged its toggle
    again, so the figure can exceed the true optimum by one action per such crossing."""
    if plan not in PLANS:
        raise ValueError(f"optimal_steps: plan must be one of {PLANS}, got {plan!r}")
    g = state.grid
    t, st = g[..., 0], g[..., 2]
    base = (t == C.EMPTY) | (t == C.FLOOR) | ((t == C.DOOR) & (st == C.OPEN))
    closed = (t == C.DOOR) & (st == C.CLOSED)
    init = jnp.full(g.shape[:2] + (4,), UNREACHED, jnp.int32).at[state.agent_pos[0], state.agent_pos[1],
                                                                  state.agent_dir].set(0)
    cost = _pose_costs(g, init, base, closed)

    def then(cost, launch, passable, action_cost=1):
        seed = jnp.where(launch & (cost < UNREACHED), cost + action_cost, UNREACHED)
        return _pose_costs(g, seed, passable, closed)

    def finish(cost, target_type):
        launch = _facing(g, lambda c: c[..., 0] == target_type)
        return jnp.min(jnp.where(launch & (cost < UNREACHED), cost + 1, UNREACHED))

    if plan == "goal":
        return finish(cost, C.GOAL)
    cost = then(cost, _facing(g, lambda c: c[..., 0] == C.KEY), base | (t == C.KEY))
    with_key = base | (t == C.KEY) | ((t == C.DOOR) & (st == C.LOCKED))
    cost = then(cost, _facing(g, lambda c: (c[..., 0] == C.DOOR) & (c[..., 2] == C.LOCKED)), with_key)
    if plan == "key_door_goal":
        return finish(cost, C.GOAL)
    cost = then(cost, _facing(g, lambda c: c[..., 0] == C.EMPTY), with_key)
    return finish(cost, C.BALL)
