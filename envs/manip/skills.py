"""MoveANearB(A, B): the 90 scripted pick-and-place skills, executed as a fixed budget of control steps.

Skill s = 9 * A + j moves object A next to object B (B = j, skipping A). At the skill's start the
controller plans 14 TCP waypoints (above A, down, settle, suction on, lift, carry at a safe height,
lower until A's bottom is 4 mm over the table, settle, release, back home), solves IK for each (warm-started chain), and
then runs them open-loop: one waypoint per control step. The destination is the point at footprint gap
`PLACE_GAP` from B, among 12 directions around B, that is clearest of the other objects and the table edge.
A skill whose A or B is not on the table is a no-op (state unchanged, `valid` False).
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


@struct.dataclass
class SkillInfo:
    valid: jax.Array  # bool: A and B on the table
    success: jax.Array  # bool: A near B, A released
    failure: jax.Array  # int32 index into FAILURES
    gripped: jax.Array  # bool: the cup held A after the grip step
    gap: jax.Array  # f32: footprint gap A-B at the end (metres)
    disturbed: jax.Array  # f32: largest displacement of another object (metres)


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


def execute(phys: core.Physics, state: core.State, skill: jax.Array) -> tuple[core.State, SkillInfo]:
    """Run MoveANearB(skill) for CONTROL_STEPS control steps (jittable, vmappable)."""
    a, b = skill_objects(jnp.asarray(skill, jnp.int32))
    valid = state.present[a] & state.present[b] & (skill >= 0) & (skill < N_SKILLS)
    actions = control_actions(phys, state, a, b)
    start_xy = core.object_pos(phys, state.data)[: core.N_OBJECTS, :2]

    def body(s, act):
        s = core.step(phys, s, act)
        return s, s.held

    end, held = jax.lax.scan(body, state, actions)
    gripped = held[5] == a
    xy = core.object_pos(phys, end.data)[: core.N_OBJECTS, :2]
    gap = goals.gaps(xy)[a, b]
    near = gap < goals.NEAR
    released = end.held < 0
    moved = jnp.linalg.norm(xy - start_xy, axis=-1)
    others = end.present & (jnp.arange(core.N_OBJECTS) != a)
    disturbed = jnp.max(jnp.where(others, moved, 0.0))
    success = valid & gripped & near & released
    failure = jnp.select(
        [~valid, ~gripped, ~released, ~near], [1, 2, 4, 3], 0
    ).astype(jnp.int32)
    out = jax.tree.map(lambda new, old: jnp.where(valid, new, old), end, state)
    info = SkillInfo(valid=valid, success=success, failure=failure, gripped=gripped & valid, gap=gap,
                     disturbed=jnp.where(valid, disturbed, 0.0))
    return out, info


def random_valid_skill(key: jax.Array, present: jax.Array) -> jax.Array:
    """A uniformly random skill whose A and B are both on the table."""
    a_all, b_all = skill_objects(jnp.arange(N_SKILLS))
    ok = present[a_all] & present[b_all]
    return jax.random.choice(key, N_SKILLS, p=ok / ok.sum())


assert len(OBJECTS) == 10 and N_SKILLS == 90
