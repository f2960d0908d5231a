"""An RGB-D camera inside JAX: one `mjx.ray` per pixel from the scene's `overhead` camera, Lambert shading.

It draws the table and the objects, not the arm (`scene.ROBOT_GROUP`): the camera of the critics, the
collector and the MPC must never lose an object under the arm's home pose. The offscreen GIFs
(`experiments.gif_manip`, C MuJoCo's renderer) still show the arm.

Runs under jit/vmap, so image critics and image baselines stay inside the compiled loop. Colours are the
geoms' rgba; normals come from the hit points of neighbouring pixels (so edges are slightly soft).
Spheres, capsules, boxes and planes are hit (mjx.ray has no cylinder; the scene uses none that show).
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from envs.manip.scene import ROBOT_GROUP

LIGHT = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
BACKGROUND = np.array([0.1, 0.1, 0.12], np.float32)
DRAWN_GROUPS = tuple(int(g != ROBOT_GROUP) for g in range(mujoco.mjNGROUP))  # mjx.ray's inclusion mask


def camera_rays(model: mujoco.MjModel, size: int, camera: str = "overhead") -> np.ndarray:
    """Unit ray directions in the camera frame [size, size, 3] (row 0 is the image top)."""
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cam < 0:
        raise ValueError(f"unknown camera {camera!r}")
    half = np.tan(np.deg2rad(model.cam_fovy[cam]) / 2)
    v, u = np.meshgrid(np.linspace(1, -1, size), np.linspace(-1, 1, size), indexing="ij")
    d = np.stack([u * half, v * half, -np.ones_like(u)], -1)
    return (d / np.linalg.norm(d, axis=-1, keepdims=True)).astype(np.float32)


def render(mx: mjx.Model, data: mjx.Data, rays: np.ndarray, cam: int = 0) -> tuple[jax.Array, jax.Array]:
    """(rgb uint8[H, W, 3], depth f32[H, W] in metres along the camera axis; 0 where nothing is hit)."""
    origin = data.cam_xpos[cam]
    world = jnp.asarray(rays) @ data.cam_xmat[cam].T
    flat = world.reshape(-1, 3)
    dist, gid = jax.vmap(lambda v: mjx.ray(mx, data, origin, v, DRAWN_GROUPS))(flat)
    hit = gid >= 0
    dist = dist.reshape(rays.shape[:2])
    hit = hit.reshape(rays.shape[:2])
    points = origin + world * dist[..., None]
    dx = jnp.diff(points, axis=1, append=points[:, -1:] * 2 - points[:, -2:-1])
    dy = jnp.diff(points, axis=0, append=points[-1:] * 2 - points[-2:-1])
    normal = jnp.cross(dx, dy)
    normal = normal / (jnp.linalg.norm(normal, axis=-1, keepdims=True) + 1e-9)
    normal = normal * jnp.sign(jnp.sum(normal * -world, -1, keepdims=True))  # face the camera
    shade = 0.55 + 0.45 * jnp.clip(normal @ jnp.asarray(LIGHT, jnp.float32), 0.0, 1.0)
    color = jnp.asarray(mx.geom_rgba)[jnp.maximum(gid, 0), :3].reshape(*rays.shape[:2], 3) * shade[..., None]
    rgb = jnp.where(hit[..., None], color, jnp.asarray(BACKGROUND))
    depth = jnp.where(hit, dist * -jnp.asarray(rays)[..., 2], 0.0)
    return (jnp.clip(rgb, 0, 1) * 255).astype(jnp.uint8), depth


def project(model: mujoco.MjModel, points: np.ndarray, camera: str = "overhead") -> np.ndarray:
    """Image coordinates of world points [..., 3] in the camera of `camera_rays`: [..., 2] = (row, column),
    each in [-1, 1] from the first pixel centre to the last (row -1 is the image top). The camera is fixed
    to the world, so this needs the model only."""
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cam < 0:
        raise ValueError(f"unknown camera {camera!r}")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    half = np.tan(np.deg2rad(model.cam_fovy[cam]) / 2)
    q = (np.asarray(points, np.float64) - data.cam_xpos[cam]) @ data.cam_xmat[cam].reshape(3, 3)
    u, v = q[..., 0] / -q[..., 2] / half, q[..., 1] / -q[..., 2] / half
    return np.stack([-v, u], -1).astype(np.float32)
