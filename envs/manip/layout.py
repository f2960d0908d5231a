"""Random initial scenes: which objects are on the table, where, and the arm's starting pose (jittable)."""

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from envs.manip import arm, core
from envs.manip.objects import OBJECTS, scene_objects
from envs.manip.scene import PARK_Y, WORKSPACE

CANDIDATES = 128  # position draws per object; the first one clear of the others is taken
MIN_GAP = 0.02  # initial footprint clearance between objects (metres)


def radii(n_distractors: int) -> np.ndarray:
    return np.array([o.radius for o in scene_objects(n_distractors)], np.float32)


def half_heights(n_distractors: int) -> np.ndarray:
    return np.array([o.half_height for o in scene_objects(n_distractors)], np.float32)


def choose_present(key: jax.Array, n_on_table: int) -> jax.Array:
    """bool[10]: a uniformly random subset of `n_on_table` task objects."""
    order = jax.random.permutation(key, len(OBJECTS))
    return jnp.zeros(len(OBJECTS), bool).at[order[:n_on_table]].set(True)


def place(key: jax.Array, on_table: jax.Array, rad: np.ndarray, min_gap: float = MIN_GAP) -> jax.Array:
    """xy [N, 2] for the objects with on_table[i], footprints at least `min_gap` apart, inside the workspace.

    Sequential rejection sampling, largest footprint first, with a fixed number of draws (static shapes);
    if no draw is clear the clearest one is used (`overlap_free` says whether that happened).
    """
    n = rad.shape[0]
    order = np.argsort(-rad, kind="stable")
    rank = np.argsort(order)  # rank[j]: when object j is placed
    rad = jnp.asarray(rad)
    (x0, x1), (y0, y1) = WORKSPACE
    keys = jax.random.split(key, n)

    def body(k, xy):
        i = jnp.asarray(order)[k]
        lo = jnp.array([x0, y0]) + rad[i]
        hi = jnp.array([x1, y1]) - rad[i]
        cand = jax.random.uniform(keys[i], (CANDIDATES, 2), minval=lo, maxval=hi)
        dist = jnp.linalg.norm(cand[:, None] - xy[None], axis=-1) - rad[None] - rad[i]
        placed = on_table & (jnp.asarray(rank) < k)
        clear = jnp.min(jnp.where(placed[None], dist, jnp.inf), axis=1)
        ok = clear >= min_gap
        pick = jnp.where(ok.any(), jnp.argmax(ok), jnp.argmax(clear))
        return xy.at[i].set(jnp.where(on_table[i], cand[pick], xy[i]))

    return jax.lax.fori_loop(0, n, body, jnp.zeros((n, 2)))


def overlap_free(xy: jax.Array, on_table: jax.Array, rad: np.ndarray, min_gap: float = MIN_GAP) -> jax.Array:
    """True when every pair of on-table footprints is at least `min_gap` apart."""
    gap = jnp.linalg.norm(xy[:, None] - xy[None], axis=-1) - rad[:, None] - rad[None]
    pair = on_table[:, None] & on_table[None] & ~jnp.eye(len(rad), dtype=bool)
    return jnp.all(~pair | (gap >= min_gap - 1e-6))


def yaw_quat(yaw: jax.Array) -> jax.Array:
    return jnp.stack([jnp.cos(yaw / 2), jnp.zeros_like(yaw), jnp.zeros_like(yaw), jnp.sin(yaw / 2)], -1)


def positions(phys: core.Physics, data):
    """The positions a fresh state needs (bodies, geoms, sites, the camera) without `mjx.forward`'s
    dynamics, which compile ~4x slower and which every step recomputes (the C path reads only qpos, qvel,
    ctrl; MJX's step begins with forward): MJX steps and camera images are bit-identical either way."""
    return mjx.camlight(phys.mx, mjx.com_pos(phys.mx, mjx.kinematics(phys.mx, data)))


def initial_state(phys: core.Physics, key: jax.Array, n_on_table: int, arm_noise: float = 0.0) -> core.State:
    """A fresh scene: `n_on_table` random objects (plus all distractors) at random poses, arm at HOME."""
    k_sub, k_xy, k_yaw, k_arm = jax.random.split(key, 4)
    nd = phys.n_distractors
    present = choose_present(k_sub, n_on_table)
    on_table = jnp.concatenate([present, jnp.ones(nd, bool)])
    rad, hh = radii(nd), half_heights(nd)
    xy = place(k_xy, on_table, rad)
    park = jnp.stack([jnp.zeros(len(rad)), PARK_Y + 0.3 * jnp.arange(len(rad))], -1)
    xy = jnp.where(on_table[:, None], xy, park)
    pos = jnp.concatenate([xy, jnp.asarray(hh)[:, None]], -1)
    quat = yaw_quat(jax.random.uniform(k_yaw, (len(rad),), minval=-np.pi, maxval=np.pi))
    q_arm = jnp.asarray(arm.HOME) + arm_noise * jax.random.uniform(k_arm, (arm.N_JOINTS,), minval=-1, maxval=1)
    free = np.asarray(phys.qadr)[:, None] + np.arange(7)  # each free joint's 7 qpos slots
    qpos = jnp.asarray(phys.model.qpos0, jnp.float32).at[: arm.N_JOINTS].set(q_arm)
    qpos = qpos.at[free].set(jnp.concatenate([pos, quat], -1))
    data = mjx.make_data(phys.mx).replace(qpos=qpos, ctrl=q_arm)
    data = positions(phys, data)
    weld = jnp.asarray(phys.model.eq_data, jnp.float32)
    return core.State(data=data, weld=weld, present=present, held=jnp.int32(-1), steps=jnp.int32(0))
