"""Batched MJX physics for the table top: the state pytree, the control-level step and the suction cup.

`Physics` holds what is static (the C model, its MJX copy, body/joint indices); `State` is the pytree
that changes. A control step holds the 7 joint targets for `substeps` physics steps; the eighth control
is the suction command. Switching suction on welds the cup to the object under it (if its top face is
within reach), at the relative pose it has then, by writing that pose into the weld's `eq_data` -- so
`eq_data` lives in the state, one per env, and is swapped into the model for each physics step.
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from envs.manip import arm
from envs.manip.objects import OBJECTS, RADII, scene_objects

N_OBJECTS = len(OBJECTS)
GRIP_XY = 0.6  # the cup grips if its centre is within this fraction of the object's footprint radius ...
GRIP_Z = (-0.02, 0.02)  # ... and the top face lies this far below/above the cup face (metres)


@struct.dataclass
class State:
    """One scene. `present[i]`: object i is on the table; `held`: the gripped object or -1."""

    data: mjx.Data
    weld: jax.Array  # f32[N_OBJECTS, mjNEQDATA]: per-object weld eq_data (only the active one matters)
    present: jax.Array  # bool[N_OBJECTS]
    held: jax.Array  # int32 scalar
    steps: jax.Array  # int32: control steps taken


@dataclasses.dataclass(frozen=True, eq=False)
class Physics:
    """The compiled scene and the indices the step needs; hashable by identity (a static jit argument)."""

    model: mujoco.MjModel
    substeps: int = 20

    def __post_init__(self):
        m = self.model
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {self.substeps}")
        with jax.ensure_compile_time_eval():  # concrete arrays even if first built inside a trace
            object.__setattr__(self, "mx", mjx.put_model(m))
        object.__setattr__(self, "cup_body", mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "suction"))
        object.__setattr__(self, "tcp_site", mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp"))
        names = [o.name for o in OBJECTS] + [f"distractor{j}" for j in range(self.n_distractors)]
        bodies = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in names])
        object.__setattr__(self, "bodies", bodies)
        object.__setattr__(self, "geoms", np.array([m.body_geomadr[b] for b in bodies]))
        object.__setattr__(self, "qadr", np.array([m.jnt_qposadr[m.body_jntadr[b]] for b in bodies]))
        object.__setattr__(self, "vadr", np.array([m.jnt_dofadr[m.body_jntadr[b]] for b in bodies]))

    @functools.cached_property
    def n_distractors(self) -> int:
        return sum(self.model.body(b).name.startswith("distractor") for b in range(self.model.nbody))

    @property
    def dt(self) -> float:
        """Seconds per control step."""
        return self.substeps * float(self.model.opt.timestep)


def object_pos(phys: Physics, data: mjx.Data) -> jax.Array:
    """World positions [N, 3] of the objects' centres (task objects, then distractors)."""
    return data.xpos[phys.bodies]


def object_quat(phys: Physics, data: mjx.Data) -> jax.Array:
    return data.xquat[phys.bodies]


def _half_extent_z(phys: Physics, data: mjx.Data) -> jax.Array:
    """Half of each object's vertical extent in its current orientation (axis-aligned bound)."""
    rows = []
    for spec, g in zip(scene_objects(phys.n_distractors), phys.geoms, strict=True):
        r = data.geom_xmat[g]
        if spec.shape == "box":
            rows.append(jnp.abs(r[2]) @ jnp.asarray(spec.size))
        elif spec.shape == "sphere":
            rows.append(jnp.asarray(spec.size[0]))
        else:
            rows.append(spec.size[0] + spec.size[1] * jnp.abs(r[2, 2]))
    return jnp.stack(rows)


def top_z(phys: Physics, data: mjx.Data) -> jax.Array:
    """Height of each object's top [N]."""
    return object_pos(phys, data)[:, 2] + _half_extent_z(phys, data)


def bottom_z(phys: Physics, data: mjx.Data) -> jax.Array:
    return object_pos(phys, data)[:, 2] - _half_extent_z(phys, data)


def tcp_pos(phys: Physics, data: mjx.Data) -> jax.Array:
    return data.site_xpos[phys.tcp_site]


def _quat_inv(q):
    return q * jnp.array([1.0, -1.0, -1.0, -1.0])


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return jnp.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])


def grip_candidate(phys: Physics, state: State) -> jax.Array:
    """The object the cup would grip now, or -1 (present, under the cup centre, top face at the cup face)."""
    return _candidate(phys, state.data, state.present)


def _candidate(phys: Physics, d, present: jax.Array) -> jax.Array:
    tcp = tcp_pos(phys, d)
    pos = object_pos(phys, d)[:N_OBJECTS]
    xy_ok = jnp.linalg.norm(pos[:, :2] - tcp[:2], axis=-1) < GRIP_XY * jnp.asarray(RADII)
    gap = top_z(phys, d)[:N_OBJECTS] - tcp[2]
    ok = present & xy_ok & (gap > GRIP_Z[0]) & (gap < GRIP_Z[1])
    return jnp.where(ok.any(), jnp.argmax(ok), -1)


def grip(phys: Physics, d, present: jax.Array, held: jax.Array, on: jax.Array, weld: jax.Array):
    """The suction switch on any data with MJX's kinematics fields (`mjx.Data`, or C MuJoCo's read through
    `reference.KinematicsView`): (held, weld) after it. Turned on with nothing held, it grips the candidate
    at the relative pose it has now (that pose becomes the object's weld row); turned off, it lets go."""
    cand = _candidate(phys, d, present)
    grab = on & (held < 0) & (cand >= 0)
    new_held = jnp.where(on, jnp.where(grab, cand, held), -1)
    i = jnp.maximum(cand, 0)
    body = jnp.asarray(phys.bodies[:N_OBJECTS])[i]
    cup_q, obj_q = d.xquat[phys.cup_body], d.xquat[body]
    relpos = d.xmat[phys.cup_body].T @ (d.xpos[body] - d.xpos[phys.cup_body])
    row = jnp.concatenate([jnp.zeros(3), relpos, _quat_mul(_quat_inv(cup_q), obj_q), jnp.ones(1)])
    row = jnp.zeros(weld.shape[1], weld.dtype).at[:11].set(row)  # [anchor, relpos, relquat, torquescale, pad]
    return new_held, jnp.where(grab, weld.at[i].set(row), weld)


def suction(phys: Physics, state: State, on: jax.Array) -> State:
    """Switch the weld: grip the candidate when turned on with nothing held, release everything when off."""
    held, weld = grip(phys, state.data, state.present, state.held, on, state.weld)
    data = state.data.replace(eq_active=jnp.arange(N_OBJECTS) == held)
    return state.replace(data=data, weld=weld, held=held)


def physics_step(phys: Physics, state: State) -> State:
    """One MJX step with this env's weld poses."""
    model = phys.mx.replace(eq_data=state.weld)
    return state.replace(data=mjx.step(model, state.data))


def step(phys: Physics, state: State, action: jax.Array) -> State:
    """Control step: action f32[8] = 7 joint-angle targets (clipped to the range) + suction (on if > 0.5).

    The position actuators' setpoints ramp linearly from the previous targets to the new ones over the
    control step's physics steps (a step change makes the arm overshoot by centimetres).
    """
    lo, hi = arm.JOINT_RANGE[:, 0], arm.JOINT_RANGE[:, 1]
    state = suction(phys, state, action[7] > 0.5)
    start, target = state.data.ctrl, jnp.clip(action[:7], lo, hi)

    def sub(i, s):
        ramp = (i + 1) / phys.substeps
        return physics_step(phys, s.replace(data=s.data.replace(ctrl=start + ramp * (target - start))))

    state = jax.lax.fori_loop(0, phys.substeps, sub, state)
    return state.replace(steps=state.steps + 1)
