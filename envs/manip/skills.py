"""MoveANearB(A, B): the 90 scripted pick-and-place skills, executed as a fixed budget of control steps.

Skill s = 9 * A + j moves object A next to object B (B = j, skipping A). At the skill's start the
controller plans 14 TCP waypoints (above A, down, settle, suction on, lift, carry at a safe height,
lower until A's bottom is 4 mm over the table, settle, release, back home), solves IK for each (warm-started chain), and
then runs them open-loop: one waypoint per control step. The destination is the point at footprint gap
`PLACE_GAP` from B, among 12 directions around B, that is clearest of the other objects and the table edge.
A skill whose A or B is not on the table is a no-op (state unchanged, `valid` False). A skill whose
relation already holds (A near B, A not in the cup) ends at once as a success: T = 0 control steps, the
state unchanged (`already` True).

Values (issue "Table-top value functions"): V_o(s) = GAMMA ** T * 1{success}, T the control steps run,
GAMMA per control step. Execution is deterministic, so one execution gives V exactly (`value`). The
closed form (`closed_form_values`) is 1 for a held relation, GAMMA ** 14 when A and B are present and the
relation does not hold, 0 when A or B is absent; it is wrong exactly where a move fails.
GAMMA = 0.98 puts a held relation (1.0) and a 14-step move (0.754) far apart, where a critic's error
cannot confuse them, and still leaves 0.754 far above an absent pair's 0.
"""

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.manip import arm, core, goals
from envs.manip.objects import NAMES, OBJECTS
from envs.manip.scene import WORKSPACE

N_SKILLS = core.N_OBJECTS * (core.N_OBJECTS - 1)
CONTROL_STEPS = 14
SAFE_Z = 0.40  # carry height of the cup face: a held 17 cm bottle clears the 17 cm bottle on the table
PLACE_GAP = 0.015  # target footprint gap to B (well under goals.NEAR)
PRESS = 0.005  # the cup aims this far below A's top face before gripping
RELEASE_CLEARANCE = 0.004
HOME_TCP = np.array([0.30, 0.0, SAFE_Z], np.float32)
DIRECTIONS = 12
FAILURES = ("none", "invalid", "no_grip", "not_near", "still_held")
GAMMA = 0.98  # discount per control step of the skill values


@struct.dataclass
class SkillInfo:
    valid: jax.Array  # bool: A and B on the table
    success: jax.Array  # bool: A near B, A released
    failure: jax.Array  # int32 index into FAILURES
    gripped: jax.Array  # bool: the cup held A after the grip step
    gap: jax.Array  # f32: footprint gap A-B at the end (metres)
    disturbed: jax.Array  # f32: largest displacement of another object (metres)
    steps: jax.Array  # int32: control steps run, T (0 for a no-op or a relation that already held)
    already: jax.Array  # bool: the relation held at the start, so the skill ended at once as a success


def _as_int(x, what: str, n: int, names=None) -> int:
    """A concrete integer id in [0, n): Python/numpy ints and 0-d integer (jax or numpy) arrays; bools,
    floats and out-of-range values raise ValueError naming the allowed values."""
    allowed = f"{', '.join(names)} or 0..{n - 1}" if names else f"an int in 0..{n - 1}"
    if names and isinstance(x, str):
        if x in names:
            return names.index(x)
        raise ValueError(f"unknown {what} {x!r}; allowed: {allowed}")
    arr = np.asarray(x) if not isinstance(x, (bool, np.bool_)) else None
    if arr is None or arr.shape != () or not np.issubdtype(arr.dtype, np.integer) or not 0 <= int(arr) < n:
        raise ValueError(f"unknown {what} {x!r}; allowed: {allowed}")
    return int(arr)


def skill_index(a: int | str, b: int | str) -> int:
    """Skill id of MoveANearB(a, b); names or indices; a clear error for unknown or equal objects."""
    a, b = (_as_int(x, "object", core.N_OBJECTS, NAMES) for x in (a, b))
    if a == b:
        raise ValueError(f"MoveANearB needs two different objects, got {NAMES[a]} twice")
    return int(a * (core.N_OBJECTS - 1) + (b if b < a else b - 1))


def skill_objects(skill: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(A, B) for skill ids (jittable inverse of `skill_index`)."""
    a = skill // (core.N_OBJECTS - 1)
    j = skill % (core.N_OBJECTS - 1)
    return a, jnp.where(j < a, j, j + 1)


def skill_name(skill: int) -> str:
    """"MoveANearB(a, b)" for a concrete skill id in [0, 90); ValueError otherwise."""
    a, b = (int(x) for x in skill_objects(jnp.int32(_as_int(skill, "skill id", N_SKILLS))))
    return f"MoveANearB({NAMES[a]}, {NAMES[b]})"


def destination(xy: jax.Array, present: jax.Array, a: jax.Array, b: jax.Array) -> jax.Array:
    """Where A's centre goes: gap PLACE_GAP from B, in the clearest of 12 directions (xy of task objects)."""
    r = jnp.asarray(goals.RADII)
    ang = 2 * jnp.pi * jnp.arange(DIRECTIONS) / DIRECTIONS
    cand = xy[b] + (r[a] + r[b] + PLACE_GAP) * jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)
    others = present & (jnp.arange(core.N_OBJECTS) != a) & (jnp.arange(core.N_OBJECTS) != b)
    gap = jnp.linalg.norm(cand[:, None] - xy[None], axis=-1) - r[None] - r[a]
    clear = jnp.min(jnp.where(others[None], gap, jnp.inf), axis=1)
    (x0, x1), (y0, y1) = WORKSPACE
    edge = jnp.min(jnp.stack([cand[:, 0] - x0, x1 - cand[:, 0], cand[:, 1] - y0, y1 - cand[:, 1]], -1), -1) - r[a]
    score = jnp.minimum(clear, 0.05) + jnp.minimum(edge, 0.0) * 10.0
    return cand[jnp.argmax(score)]


def plan(phys: core.Physics, state: core.State, a: jax.Array, b: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The skill's 14 TCP waypoints [14, 3] and suction flags [14]."""
    d = state.data
    pos = core.object_pos(phys, d)[: core.N_OBJECTS]
    top, bottom = core.top_z(phys, d)[a], core.bottom_z(phys, d)[a]
    dest = destination(pos[:, :2], state.present, a, b)
    start = core.tcp_pos(phys, d)
    above_a = jnp.concatenate([pos[a, :2], jnp.array([SAFE_Z])])
    above_p = jnp.concatenate([dest, jnp.array([SAFE_Z])])
    grip = jnp.concatenate([pos[a, :2], (top - PRESS)[None]])
    release_z = RELEASE_CLEARANCE + (top - PRESS) - bottom
    place = jnp.concatenate([dest, release_z[None]])
    home = jnp.asarray(HOME_TCP)
    lift = lambda p, dz: p.at[2].add(dz)
    way = jnp.stack([
        0.5 * (start + above_a).at[2].set(SAFE_Z), above_a, lift(grip, 0.05), grip,
        grip, grip, above_a, above_p,
        lift(place, 0.04), place, place, place, above_p, home,
    ])
    suction = jnp.array([0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 0, 0], jnp.float32)
    return way, suction


def joint_targets(way: jax.Array, q0: jax.Array) -> jax.Array:
    """IK for each waypoint, each warm-started from the previous solution: [14, 7]."""

    def body(q, target):
        q = arm.ik(target, q)
        return q, q

    return jax.lax.scan(body, q0, way)[1]


def control_actions(phys: core.Physics, state: core.State, a: jax.Array, b: jax.Array) -> jax.Array:
    """The f32[CONTROL_STEPS, 8] control actions (joint targets + suction) of MoveANearB(a, b) from `state`."""
    way, suction = plan(phys, state, a, b)
    q = joint_targets(way, state.data.qpos[: arm.N_JOINTS])
    return jnp.concatenate([q, suction[:, None]], -1)


def relation_holds(phys: core.Physics, state: core.State) -> jax.Array:
    """bool[90]: for every skill, its relation already holds (A and B present, A near B, A not in the cup)."""
    return _holds(core.object_pos(phys, state.data)[: core.N_OBJECTS, :2], state.present, state.held)


def _holds(xy, present, held):
    a, b = skill_objects(jnp.arange(N_SKILLS))
    return goals.near_matrix(xy, present)[a, b] & (held != a)


def closed_form(xy: jax.Array, present: jax.Array, held: jax.Array, gamma: float = GAMMA) -> jax.Array:
    """f32[90] from the task objects' xy f32[N, 2], presence bool[N] and the held object (-1: none): 1 where
    the relation holds, gamma ** 14 where A and B are on the table, 0 where A or B is absent."""
    a, b = skill_objects(jnp.arange(N_SKILLS))
    both = present[a] & present[b]
    return jnp.where(_holds(xy, present, held), 1.0, jnp.where(both, jnp.float32(gamma) ** CONTROL_STEPS, 0.0))


def closed_form_values(phys: core.Physics, state: core.State, gamma: float = GAMMA) -> jax.Array:
    """f32[90], the values without executing (`closed_form` of the state). Wrong only where a move fails."""
    return closed_form(core.object_pos(phys, state.data)[: core.N_OBJECTS, :2], state.present, state.held, gamma)


def value(info: SkillInfo, gamma: float = GAMMA) -> jax.Array:
    """f32: the executed skill's value gamma ** T * 1{success} (exact: execution is deterministic)."""
    return jnp.where(info.success, jnp.float32(gamma) ** info.steps.astype(jnp.float32), 0.0)


@struct.dataclass
class Begin:
    """What a skill knows at its start: its objects, whether it runs, and where the objects were."""

    a: jax.Array
    b: jax.Array
    valid: jax.Array  # A and B on the table
    already: jax.Array  # the relation holds: an immediate success
    ran: jax.Array  # valid and not already: the control steps run
    start_xy: jax.Array  # f32[N, 2]
    gap0: jax.Array


def begin(phys: core.Physics, state: core.State, skill: jax.Array) -> Begin:
    skill = jnp.asarray(skill, jnp.int32)
    a, b = skill_objects(skill)
    valid = state.present[a] & state.present[b] & (skill >= 0) & (skill < N_SKILLS)
    start_xy = core.object_pos(phys, state.data)[: core.N_OBJECTS, :2]
    gap0 = goals.gaps(start_xy)[a, b]
    already = valid & (gap0 < goals.NEAR) & (state.held != a)
    return Begin(a, b, valid, already, valid & ~already, start_xy, gap0)


def finish(phys: core.Physics, state: core.State, end: core.State, held: jax.Array, bg: Begin):
    """(state, SkillInfo) from the end of the control steps (`end`, the cup's object after each step
    `held` [14]); the start state where the skill did not run."""
    a, b, ran = bg.a, bg.b, bg.ran
    gripped = held[5] == a
    xy = core.object_pos(phys, end.data)[: core.N_OBJECTS, :2]
    gap = jnp.where(ran, goals.gaps(xy)[a, b], bg.gap0)
    near = gap < goals.NEAR
    released = end.held < 0
    moved = jnp.linalg.norm(xy - bg.start_xy, axis=-1)
    others = end.present & (jnp.arange(core.N_OBJECTS) != a)
    disturbed = jnp.max(jnp.where(others, moved, 0.0))
    success = bg.already | (ran & gripped & near & released)
    failure = jnp.select([~bg.valid, bg.already, ~gripped, ~released, ~near], [1, 0, 2, 4, 3], 0).astype(jnp.int32)
    out = jax.tree.map(lambda new, old: jnp.where(ran, new, old), end, state)
    info = SkillInfo(valid=bg.valid, success=success, failure=failure, gripped=gripped & ran, gap=gap,
                     disturbed=jnp.where(ran, disturbed, 0.0), steps=jnp.where(ran, CONTROL_STEPS, 0).astype(jnp.int32),
                     already=bg.already)
    return out, info


def execute(phys: core.Physics, state: core.State, skill: jax.Array) -> tuple[core.State, SkillInfo]:
    """Run MoveANearB(skill) for CONTROL_STEPS control steps in MJX (jittable, vmappable); a no-op when A or
    B is absent, and an immediate success (0 steps) when the relation already holds."""
    bg = begin(phys, state, skill)

    def move(s):
        def body(s, act):
            s = core.step(phys, s, act)
            return s, s.held

        return jax.lax.scan(body, s, control_actions(phys, s, bg.a, bg.b))

    # a cond skips the physics for one state; under vmap it becomes a select (both branches run)
    end, held = jax.lax.cond(bg.ran, move, lambda s: (s, jnp.full((CONTROL_STEPS,), -1, jnp.int32)), state)
    return finish(phys, state, end, held, bg)


def random_valid_skill(key: jax.Array, present: jax.Array) -> jax.Array:
    """A uniformly random skill whose A and B are both on the table."""
    a_all, b_all = skill_objects(jnp.arange(N_SKILLS))
    ok = present[a_all] & present[b_all]
    return jax.random.choice(key, N_SKILLS, p=ok / ok.sum())


assert len(OBJECTS) == 10 and N_SKILLS == 90
