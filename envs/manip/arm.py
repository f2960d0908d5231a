"""The 7-joint arm with a suction cup: its geometry (shared by the MJCF and the JAX kinematics), FK and IK.

The MJCF in `scene.py` is generated from `LINKS`, so `fk` here is the same chain MuJoCo builds (a test
compares it with `mj_kinematics`). Joints alternate yaw/pitch axes (z, y, z, y, z, y, z); the tool
centre point (TCP) is the face of the suction cup. The eighth control is the suction command.
"""

import jax
import jax.numpy as jnp
import numpy as np

# (name, offset from the parent body in metres, joint axis, joint range in radians)
LINKS: tuple[tuple[str, tuple[float, float, float], tuple[int, int, int], tuple[float, float]], ...] = (
    ("base_yaw", (0.0, 0.0, 0.05), (0, 0, 1), (-2.9, 2.9)),
    ("shoulder", (0.0, 0.0, 0.20), (0, 1, 0), (-2.0, 2.0)),
    ("upper_roll", (0.0, 0.0, 0.225), (0, 0, 1), (-2.9, 2.9)),
    ("elbow", (0.0, 0.0, 0.225), (0, 1, 0), (-2.6, 2.6)),
    ("fore_roll", (0.0, 0.0, 0.225), (0, 0, 1), (-2.9, 2.9)),
    ("wrist", (0.0, 0.0, 0.225), (0, 1, 0), (-2.6, 2.6)),
    ("wrist_roll", (0.0, 0.0, 0.06), (0, 0, 1), (-2.9, 2.9)),
)
TCP_OFFSET = (0.0, 0.0, 0.10)  # suction-cup face in the last link's frame
N_JOINTS = len(LINKS)
JOINT_RANGE = np.array([r for *_, r in LINKS], np.float32)
# Elbow-up pose with the cup pointing down over the middle of the workspace (solved once by `ik`).
HOME = np.array([0.0, 0.25, 0.0, 1.85, 0.0, 1.04, 0.0], np.float32)


def _rot(axis: tuple[int, int, int], angle: jax.Array) -> jax.Array:
    c, s = jnp.cos(angle), jnp.sin(angle)
    if axis == (0, 0, 1):
        return jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return jnp.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def fk(q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """TCP position [3] and orientation matrix [3, 3] in the arm-base frame for joint angles q [7]."""
    pos, rot = jnp.zeros(3), jnp.eye(3)
    for i, (_, offset, axis, _) in enumerate(LINKS):
        pos = pos + rot @ jnp.asarray(offset)
        rot = rot @ _rot(axis, q[i])
    return pos + rot @ jnp.asarray(TCP_OFFSET), rot


def _residual(q: jax.Array, target: jax.Array) -> jax.Array:
    pos, rot = fk(q)
    return jnp.concatenate([pos - target, 0.3 * (rot[:, 2] - jnp.array([0.0, 0.0, -1.0]))])


def ik(target: jax.Array, q0: jax.Array, iters: int = 30, damping: float = 0.02, rest: float = 1e-4) -> jax.Array:
    """Joint angles that put the TCP at `target` (base frame) with the cup pointing straight down.

    Damped least squares from `q0`, pulled weakly towards `q0`'s wrist roll and `HOME` elsewhere so the
    redundant joint stays put; clipped to the joint range.
    """
    lo, hi = jnp.asarray(JOINT_RANGE[:, 0]), jnp.asarray(JOINT_RANGE[:, 1])
    nominal = jnp.asarray(HOME).at[6].set(q0[6])

    def body(_, q):
        r = _residual(q, target)
        j = jax.jacfwd(_residual)(q, target)
        h = j.T @ j + damping**2 * jnp.eye(N_JOINTS)
        dq = jnp.linalg.solve(h, -j.T @ r - rest * (q - nominal))
        return jnp.clip(q + jnp.clip(dq, -0.5, 0.5), lo, hi)

    return jax.lax.fori_loop(0, iters, body, q0)
