"""C MuJoCo twins of the MJX state and control step, for reference tests and the CPU baseline benchmark."""

import copy
from collections.abc import Callable

import mujoco
import numpy as np
from flax import struct

from envs.manip import arm, core


def to_mujoco(phys: core.Physics, state: core.State) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A C model (with this state's weld poses) and data holding one unbatched State."""
    m = copy.copy(phys.model)
    m.eq_data[:] = np.asarray(state.weld, np.float64)
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(state.data.qpos)
    d.qvel[:] = np.asarray(state.data.qvel)
    d.ctrl[:] = np.asarray(state.data.ctrl)
    d.eq_active[:] = np.asarray(state.data.eq_active)
    mujoco.mj_forward(m, d)
    return m, d


def step(m: mujoco.MjModel, d: mujoco.MjData, action: np.ndarray, substeps: int,
         after: Callable[[int], None] | None = None) -> None:
    """`core.step` without the suction switch (the weld stays as it is): ramped joint targets, `substeps` steps.

    `after(i)`, if given, runs after physics step i (e.g. to render a frame).
    """
    lo, hi = arm.JOINT_RANGE[:, 0], arm.JOINT_RANGE[:, 1]
    start, target = d.ctrl.copy(), np.clip(action[:7], lo, hi)
    for i in range(substeps):
        d.ctrl[:] = start + (i + 1) / substeps * (target - start)
        mujoco.mj_step(m, d)
        if after is not None:
            after(i)


@struct.dataclass
class KinematicsView:
    """C MuJoCo data read through MJX's field names and shapes (xmat, geom_xmat as [n, 3, 3]), so the
    kinematic helpers of `core` (object poses, top faces, the cup's grip) run on it unchanged (a pytree:
    it can enter a jitted function)."""

    xpos: np.ndarray
    xquat: np.ndarray
    xmat: np.ndarray
    geom_xmat: np.ndarray
    site_xpos: np.ndarray

    @classmethod
    def of(cls, d: mujoco.MjData) -> "KinematicsView":
        f32 = lambda x: np.asarray(x, np.float32)
        return cls(f32(d.xpos), f32(d.xquat), f32(d.xmat).reshape(-1, 3, 3), f32(d.geom_xmat).reshape(-1, 3, 3),
                   f32(d.site_xpos))
