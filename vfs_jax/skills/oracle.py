"""Oracle skills: BFS over MiniGrid's (position x direction) dynamics, exact values, oracle actions.

`distance_map` is a multi-source reverse BFS from every pose where the skill's final action works
(`launch_mask`), relaxed tau times, so it is exact up to the horizon. From it the oracle policy reads
its next action and the exact value is V*(s) = gamma ** n for the n <= tau steps it needs (1 when the
skill has already succeeded, 0 when it cannot run or needs more than tau steps).
"""

import jax
import jax.numpy as jnp
import numpy as np

from envs.maze import constants as C
from envs.maze.core import can_overlap
from envs.maze.grid import front_cells, per_direction, shift
from envs.maze.state import State
from vfs_jax.skills.library import GAMMA, KINDS, Skill

INF = jnp.int32(1 << 20)
GOTO, PICKUP, DROP, OPEN, UNLOCK = (KINDS.index(k) for k in ("goto", "pickup", "drop", "open", "unlock"))
_DIRS = jnp.asarray(C.DIR_TO_VEC)


def library_arrays(library: tuple[Skill, ...]) -> dict:
    """The library as arrays indexed by skill id (so a traced skill id selects its parameters)."""
    return {
        "kind": np.asarray([KINDS.index(s.kind) for s in library], np.int32),
        "obj": np.asarray([s.obj for s in library], np.int32),
        "navigates": np.asarray([s.navigates for s in library]),
        "tau": np.asarray([s.tau for s in library], np.int32),
        "final": np.asarray([final_action(s.kind, s.obj) for s in library], np.int32),
    }


def param(params: dict, name: str, skill) -> jax.Array:
    """One field of `library_arrays` for a (possibly traced) skill id."""
    return jnp.asarray(params[name])[skill]


def final_action(kind: str, obj: int) -> int:
    """The action that completes the skill from a launch pose (-1: arriving is the success)."""
    if kind == "goto":
        return C.FORWARD if obj == C.GOAL else -1
    return {"pickup": C.PICKUP, "drop": C.DROP, "open": C.TOGGLE, "unlock": C.TOGGLE}[kind]


def nav_passable(grid):
    """Cells a skill may walk through: MiniGrid-passable, but never the goal or lava."""
    t = grid[..., 0]
    return can_overlap(grid) & (t != C.GOAL) & (t != C.LAVA)


def _holds_key_for(state, color):
    return (state.carrying[0] == C.KEY) & (state.carrying[1] == color)


def launch_mask(state: State, kind, obj):
    """bool[W, H, 4]: poses from which the skill's final action (or arrival) succeeds."""
    front = front_cells(state.grid)
    ft, fc, fs = front[..., 0], front[..., 1], front[..., 2]
    is_door = ft == C.DOOR
    openable = is_door & ((fs == C.CLOSED) | ((fs == C.LOCKED) & _holds_key_for(state, fc)))
    goto = jnp.where(obj == C.DOOR, openable, ft == obj)
    mask = jnp.select(
        [kind == GOTO, kind == PICKUP, kind == DROP, kind == OPEN],
        [goto, ft == obj, _drop_spots(state.grid), is_door & (fs == C.CLOSED)],
        is_door & (fs == C.LOCKED) & _holds_key_for(state, fc),
    )
    xs = jnp.arange(state.grid.shape[0])[:, None]
    ys = jnp.arange(state.grid.shape[1])[None, :]
    here = (xs == state.agent_pos[0]) & (ys == state.agent_pos[1])
    return mask & (nav_passable(state.grid) | here)[..., None]


def _drop_spots(grid):
    """bool[W, H, 4]: poses where dropping cannot block a doorway: the agent is not in a doorway and
    the empty cell in front touches no door."""
    t = grid[..., 0]
    door = t == C.DOOR
    near_door = door | jnp.any(per_direction(door, False), axis=2)
    return per_direction((t == C.EMPTY) & ~near_door, False) & ~door[..., None]


def precondition(state: State, kind, obj):
    """What the skill needs in hand: Pickup empty hands, Drop the object, Unlock a key."""
    carried = state.carrying[0].astype(jnp.int32)
    return jnp.select([kind == PICKUP, kind == DROP, kind == UNLOCK], [carried == 0, carried == obj, carried == C.KEY],
                      True)


def success(state: State, kind, obj):
    """The skill's success predicate."""
    fwd = jnp.clip(state.agent_pos + _DIRS[state.agent_dir], 0, jnp.array(state.grid.shape[:2]) - 1)
    f = state.grid[fwd[0], fwd[1]]
    under = state.grid[state.agent_pos[0], state.agent_pos[1], 0]
    carried = state.carrying[0].astype(jnp.int32)
    door_open = (f[0] == C.DOOR) & (f[2] == C.OPEN)
    openable = (f[0] == C.DOOR) & ((f[2] == C.CLOSED) | ((f[2] == C.LOCKED) & _holds_key_for(state, f[1])))
    goto = jnp.select([obj == C.GOAL, obj == C.DOOR], [under == C.GOAL, openable], f[0] == obj)
    return jnp.select(
        [kind == GOTO, kind == PICKUP, kind == DROP],
        [goto, carried == obj, (f[0] == obj) & (carried == 0)],
        door_open,
    )


def distance_map(state: State, kind, obj, iters: int):
    """int32[W, H, 4]: low-level steps to reach a launch pose (INF beyond `iters`)."""
    launch = launch_mask(state, kind, obj)
    passable = nav_passable(state.grid)
    # moving forward from (x, y, d) needs the cell in front to be passable
    fwd_ok = per_direction(passable, False)

    def relax(_, d):
        fwd = jnp.stack([shift(d[..., i], int(dx), int(dy), INF) for i, (dx, dy) in enumerate(C.DIR_TO_VEC)], 2)
        fwd = jnp.where(fwd_ok, fwd, INF)
        turn = jnp.minimum(jnp.roll(d, 1, axis=2), jnp.roll(d, -1, axis=2))
        return jnp.minimum(d, jnp.minimum(fwd, turn) + 1)

    return jax.lax.fori_loop(0, iters, relax, jnp.where(launch, 0, INF))


def oracle_action(state: State, dist, final):
    """The BFS-optimal next action: the final action at a launch pose, else the first of forward,
    left, right that lowers the distance."""
    x, y, d = state.agent_pos[0], state.agent_pos[1], state.agent_dir
    here = dist[x, y, d]
    dx, dy = _DIRS[d][0], _DIRS[d][1]
    w, h = dist.shape[:2]
    fx, fy = jnp.clip(x + dx, 0, w - 1), jnp.clip(y + dy, 0, h - 1)
    fwd_ok = nav_passable(state.grid)[fx, fy]
    fwd = jnp.where(fwd_ok, dist[fx, fy, d], INF)
    left, right = dist[x, y, (d + 3) % 4], dist[x, y, (d + 1) % 4]
    nav = jnp.select([fwd < here, left < here], [C.FORWARD, C.LEFT], jnp.where(right < here, C.RIGHT, C.DONE))
    return jnp.where(here == 0, jnp.where(final >= 0, final, C.DONE), nav).astype(jnp.int32)


def skill_steps(state: State, params: dict, skill):
    """(already succeeded, can run, n): the oracle's step count n for skill id `skill`."""
    kind, obj, tau = (param(params, k, skill) for k in ("kind", "obj", "tau"))
    done = success(state, kind, obj)
    dist = distance_map(state, kind, obj, int(params["tau"].max()))
    nav = dist[state.agent_pos[0], state.agent_pos[1], state.agent_dir]
    n = nav + (param(params, "final", skill) >= 0).astype(jnp.int32)
    reach = jnp.where(param(params, "navigates", skill), nav < INF, nav == 0)
    can_run = ~done & precondition(state, kind, obj) & reach & (n <= tau)
    return done, can_run, jnp.where(done, 0, n)


def exact_values(state: State, library: tuple[Skill, ...], gamma: float = GAMMA):
    """float32[k]: V*_o(s) = gamma ** n for every skill of the library (the oracle VFS)."""
    params = library_arrays(library)

    def walking(i):
        done, can_run, n = skill_steps(state, params, i)
        return jnp.where(done, 1.0, jnp.where(can_run, gamma ** n.astype(jnp.float32), 0.0))

    def in_place(i):
        # Pickup, OpenDoor, UnlockDoor act from where the agent stands: no BFS needed
        kind, obj = param(params, "kind", i), param(params, "obj", i)
        done = success(state, kind, obj)
        here = launch_mask(state, kind, obj)[state.agent_pos[0], state.agent_pos[1], state.agent_dir]
        return jnp.where(done, 1.0, jnp.where(precondition(state, kind, obj) & here, gamma, 0.0))

    values = jnp.zeros(len(library), jnp.float32)
    for fn, ids in ((walking, [i for i, s in enumerate(library) if s.navigates]),
                    (in_place, [i for i, s in enumerate(library) if not s.navigates])):
        if ids:
            values = values.at[jnp.asarray(ids)].set(jax.vmap(fn)(jnp.asarray(ids)).astype(jnp.float32))
    return values
