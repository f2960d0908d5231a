"""Oracle skills: exact step counts, values and actions from BFS over MiniGrid's (x, y, dir) dynamics.

One forward BFS from the agent's pose, on bit-packed pose sets (`posebits`), gives every walking
skill's step count at once: the first round that touches one of its launch poses (where its final
action works, `launch_mask`). The exact value is V*(s) = gamma ** n for the n <= tau steps it needs
(1 when the skill has already succeeded, 0 when it cannot run or needs more than tau). The oracle
policy does one reverse BFS per execution (layers of poses within r steps of the launch set) and
descends it greedily. `reference.py` keeps the first, slower oracle that tests compare this one with.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from envs.maze import constants as C
from envs.maze.core import can_overlap
from envs.maze.grid import front_cells, per_direction
from envs.maze.state import State
from vfs_jax.skills import posebits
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
    """One field of `library_arrays` for a (possibly traced) skill id, which must be in range."""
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


def launch_mask(state: State, kind, obj, front=None):
    """bool[W, H, 4]: poses from which the skill's final action (or arrival) succeeds. With Python
    ints for `kind` and `obj` only that skill's rule is built; `front` may pass `front_cells(grid)`."""
    front = front_cells(state.grid) if front is None else front
    ft, fc, fs = front[..., 0], front[..., 1], front[..., 2]
    is_door = ft == C.DOOR
    rules = {
        GOTO: lambda: (is_door & ((fs == C.CLOSED) | ((fs == C.LOCKED) & _holds_key_for(state, fc)))
                       if obj == C.DOOR else ft == obj),
        PICKUP: lambda: ft == obj,
        DROP: lambda: _drop_spots(state.grid),
        OPEN: lambda: is_door & (fs == C.CLOSED),
        UNLOCK: lambda: is_door & (fs == C.LOCKED) & _holds_key_for(state, fc),
    }
    if isinstance(kind, (int, np.integer)) and isinstance(obj, (int, np.integer)):
        mask = rules[int(kind)]()
    else:
        openable = is_door & ((fs == C.CLOSED) | ((fs == C.LOCKED) & _holds_key_for(state, fc)))
        goto = jnp.where(obj == C.DOOR, openable, ft == obj)
        mask = jnp.select([kind == GOTO, kind == PICKUP, kind == DROP, kind == OPEN],
                          [goto, ft == obj, _drop_spots(state.grid), rules[OPEN]()], rules[UNLOCK]())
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


def analyse(state: State, library: tuple[Skill, ...]):
    """(already succeeded, can run, n), each [k]: the oracle's step count n for every skill, from one
    forward BFS of max(tau) rounds shared by all walking skills."""
    p = library_arrays(library)
    w, h = state.grid.shape[:2]
    front = front_cells(state.grid)
    x, y, d = state.agent_pos[0], state.agent_pos[1], state.agent_dir
    masks = {}

    def mask(s):  # Drop's launch poses do not depend on the object: build each distinct mask once
        key = (s.kind, None if s.kind == "drop" else s.obj)
        if key not in masks:
            masks[key] = launch_mask(state, KINDS.index(s.kind), s.obj, front)
        return masks[key]

    walking = [i for i, s in enumerate(library) if s.navigates]
    nav = [None] * len(library)
    if walking:
        targets = jnp.stack([posebits.pack(mask(library[i])) for i in walking])
        start = posebits.single(w, h, state.agent_pos, d)
        hits = posebits.first_hits(start, posebits.pack(nav_passable(state.grid)), targets, int(p["tau"].max()), INF)
        for j, i in enumerate(walking):
            nav[i] = hits[j]
    for i, s in enumerate(library):
        if not s.navigates:  # Pickup, OpenDoor, UnlockDoor act from where the agent stands
            nav[i] = jnp.where(mask(s)[x, y, d], 0, INF)
    nav = jnp.stack(nav).astype(jnp.int32)
    done = jnp.stack([success(state, KINDS.index(s.kind), s.obj) for s in library])
    pre = jnp.stack([precondition(state, KINDS.index(s.kind), s.obj) for s in library])
    n = nav + (p["final"] >= 0).astype(jnp.int32)
    reach = jnp.where(p["navigates"], nav < INF, nav == 0)
    can_run = ~done & pre & reach & (n <= p["tau"])
    return done, can_run, jnp.where(done, 0, n)


def exact_values(state: State, library: tuple[Skill, ...], gamma: float = GAMMA):
    """float32[k]: V*_o(s) = gamma ** n for every skill of the library (the oracle VFS)."""
    done, can_run, n = analyse(state, library)
    return jnp.where(done, 1.0, jnp.where(can_run, gamma ** n.astype(jnp.float32), 0.0)).astype(jnp.float32)


def policy_layers(state: State, kind, obj, rounds: int):
    """uint32[rounds + 1, 4, H]: the oracle policy's per-execution map, poses within r steps of a launch
    pose. Exact for the whole execution: while a skill walks, nothing in the grid moves."""
    w = state.grid.shape[0]
    launch = posebits.pack(launch_mask(state, kind, obj))
    return posebits.distance_layers(launch, posebits.pack(nav_passable(state.grid)), w, rounds)


def skill_steps(state: State, library: tuple[Skill, ...], skill):
    """(already succeeded, can run, n) for one (possibly traced) skill id, from the same reverse BFS the
    oracle policy maps with (`policy_layers`), so an execution's gate and its map are one computation."""
    p = library_arrays(library)
    kind, obj, tau, final = (param(p, f, skill) for f in ("kind", "obj", "tau", "final"))
    rounds = int(p["tau"].max())
    done = success(state, kind, obj)
    nav = posebits.distance(policy_layers(state, kind, obj, rounds), state.agent_pos, state.agent_dir)
    n = nav + (final >= 0).astype(jnp.int32)
    reach = jnp.where(param(p, "navigates", skill), nav <= rounds, nav == 0)
    can_run = ~done & precondition(state, kind, obj) & reach & (n <= tau)
    return done, can_run, jnp.where(done, 0, n)


def oracle_action(state: State, layers, final):
    """The BFS-optimal next action: the final action at a launch pose, else the first of forward,
    left, right that lowers the distance (the reference oracle's tie-break)."""
    d, pos = state.agent_dir, state.agent_pos
    here = posebits.distance(layers, pos, d)
    w, h = state.grid.shape[:2]
    fpos = jnp.clip(pos + _DIRS[d], 0, jnp.array([w - 1, h - 1]))
    cell = state.grid[fpos[0], fpos[1]]
    fwd_ok = can_overlap(cell) & (cell[0] != C.GOAL) & (cell[0] != C.LAVA)
    unreached = layers.shape[0]
    fwd = jnp.where(fwd_ok, posebits.distance(layers, fpos, d), unreached)
    left, right = posebits.distance(layers, pos, (d + 3) % 4), posebits.distance(layers, pos, (d + 1) % 4)
    nav = jnp.select([fwd < here, left < here], [C.FORWARD, C.LEFT], jnp.where(right < here, C.RIGHT, C.DONE))
    return jnp.where(here == 0, jnp.where(final >= 0, final, C.DONE), nav).astype(jnp.int32)


@dataclass(frozen=True)
class OraclePolicy:
    """BFS-optimal policies for every skill of `library`, all gated by the oracle's initiation."""

    library: tuple[Skill, ...]

    @property
    def gated(self) -> tuple[bool, ...]:
        return (True,) * len(self.library)

    def groups(self):
        """Every skill in one program (`policy_eval.skill_groups`): the map is the same BFS for any id."""
        return [(tuple(range(len(self.library))), self)]

    def begin(self, state, skill):
        p = library_arrays(self.library)
        return policy_layers(state, param(p, "kind", skill), param(p, "obj", skill), int(p["tau"].max()))

    def act(self, ctx, state, skill):
        return oracle_action(state, ctx, param(library_arrays(self.library), "final", skill))
