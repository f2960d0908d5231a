"""RGB rendering drawn like MiniGrid's tiles (3x supersampled shapes), as a jittable atlas lookup.

The tile atlas (every type x colour x state x agent direction) is painted once in numpy per tile size;
`render` is then a gather, so it runs inside compiled rollouts (for figures and GIFs).
"""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from envs.maze import constants as C

_SUBDIVS = 3
_BLACK = (0, 0, 0)


def _rect(x, y, x0, x1, y0, y1):
    return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)


def _circle(x, y, cx, cy, r):
    return (x - cx) ** 2 + (y - cy) ** 2 <= r * r


def _segment(x, y, x0, y0, x1, y1, r):
    d = np.array([x1 - x0, y1 - y0], np.float32)
    length = float(np.linalg.norm(d))
    d = d / length
    a = np.clip((x - x0) * d[0] + (y - y0) * d[1], 0, length)
    return np.hypot(x - (x0 + a * d[0]), y - (y0 + a * d[1])) <= r


def _triangle(x, y, a, b, c):
    a, b, c = (np.asarray(p, np.float32) for p in (a, b, c))
    v0, v1 = c - a, b - a
    px, py = x - a[0], y - a[1]
    d00, d01, d11 = v0 @ v0, v0 @ v1, v1 @ v1
    d02, d12 = v0[0] * px + v0[1] * py, v1[0] * px + v1[1] * py
    inv = 1 / (d00 * d11 - d01 * d01)
    u, v = (d11 * d02 - d01 * d12) * inv, (d00 * d12 - d01 * d02) * inv
    return (u >= 0) & (v >= 0) & (u + v < 1)


def _paint_object(img, x, y, t, color, state):
    c = C.COLOR_RGB[color].astype(np.float64)
    if t == C.WALL or t == C.GOAL:
        img[_rect(x, y, 0, 1, 0, 1)] = c
    elif t == C.FLOOR:
        img[_rect(x, y, 0.031, 1, 0.031, 1)] = c / 2
    elif t == C.LAVA:
        img[_rect(x, y, 0, 1, 0, 1)] = (255, 128, 0)
        for i in range(3):
            lo, hi = 0.3 + 0.2 * i, 0.4 + 0.2 * i
            for x0, y0, x1, y1 in ((0.1, lo, 0.3, hi), (0.3, hi, 0.5, lo), (0.5, lo, 0.7, hi), (0.7, hi, 0.9, lo)):
                img[_segment(x, y, x0, y0, x1, y1, 0.03)] = _BLACK
    elif t == C.DOOR and state == C.OPEN:
        img[_rect(x, y, 0.88, 1.0, 0.0, 1.0)] = c
        img[_rect(x, y, 0.92, 0.96, 0.04, 0.96)] = _BLACK
    elif t == C.DOOR and state == C.LOCKED:
        img[_rect(x, y, 0, 1, 0, 1)] = c
        img[_rect(x, y, 0.06, 0.94, 0.06, 0.94)] = 0.45 * c
        img[_rect(x, y, 0.52, 0.75, 0.50, 0.56)] = c
    elif t == C.DOOR:
        img[_rect(x, y, 0, 1, 0, 1)] = c
        img[_rect(x, y, 0.04, 0.96, 0.04, 0.96)] = _BLACK
        img[_rect(x, y, 0.08, 0.92, 0.08, 0.92)] = c
        img[_rect(x, y, 0.12, 0.88, 0.12, 0.88)] = _BLACK
        img[_circle(x, y, 0.75, 0.50, 0.08)] = c
    elif t == C.KEY:
        for box in ((0.50, 0.63, 0.31, 0.88), (0.38, 0.50, 0.59, 0.66), (0.38, 0.50, 0.81, 0.88)):
            img[_rect(x, y, *box)] = c
        img[_circle(x, y, 0.56, 0.28, 0.190)] = c
        img[_circle(x, y, 0.56, 0.28, 0.064)] = _BLACK
    elif t == C.BALL:
        img[_circle(x, y, 0.5, 0.5, 0.31)] = c
    elif t == C.BOX:
        img[_rect(x, y, 0.12, 0.88, 0.12, 0.88)] = c
        img[_rect(x, y, 0.18, 0.82, 0.18, 0.82)] = _BLACK
        img[_rect(x, y, 0.16, 0.84, 0.47, 0.53)] = c


def paint_tile(t: int, color: int, state: int, agent_dir: int | None, tile_size: int = 32) -> np.ndarray:
    """One tile, uint8[tile_size, tile_size, 3]: grid lines, the object, then the agent triangle."""
    n = tile_size * _SUBDIVS
    y, x = (np.mgrid[0:n, 0:n] + 0.5) / n
    img = np.zeros((n, n, 3), np.uint8)
    img[_rect(x, y, 0, 0.031, 0, 1) | _rect(x, y, 0, 1, 0, 0.031)] = (100, 100, 100)
    _paint_object(img, x, y, t, color, state)
    if agent_dir is not None:
        th = -0.5 * math.pi * agent_dir
        xr = 0.5 + (x - 0.5) * math.cos(th) - (y - 0.5) * math.sin(th)
        yr = 0.5 + (y - 0.5) * math.cos(th) + (x - 0.5) * math.sin(th)
        img[_triangle(xr, yr, (0.12, 0.19), (0.87, 0.50), (0.12, 0.81))] = (255, 0, 0)
    small = img.reshape(tile_size, _SUBDIVS, tile_size, _SUBDIVS, 3).mean(axis=3).mean(axis=1)
    return small.astype(np.uint8)


@functools.lru_cache(maxsize=4)
def tile_atlas(tile_size: int = 32) -> np.ndarray:
    """uint8[11, 6, 3, 5, ts, ts, 3]: tiles by (type, colour, state, agent slot: 0 none, 1+dir)."""
    atlas = np.zeros((11, C.NUM_COLORS, 3, 5, tile_size, tile_size, 3), np.uint8)
    for t in range(11):
        for c in range(C.NUM_COLORS):
            for s in range(3):
                for a in range(5):
                    atlas[t, c, s, a] = paint_tile(t, c, s, None if a == 0 else a - 1, tile_size)
    return atlas


def render(state, tile_size: int = 32) -> jax.Array:
    """uint8[H * tile_size, W * tile_size, 3] of one (unbatched) state, like MiniGrid's `get_frame`
    with `highlight=False`."""
    atlas = jnp.asarray(tile_atlas(tile_size))
    g = state.grid.astype(jnp.int32)
    w, h = g.shape[0], g.shape[1]
    xs = jnp.arange(w)[:, None]
    ys = jnp.arange(h)[None, :]
    here = (xs == state.agent_pos[0]) & (ys == state.agent_pos[1])
    slot = jnp.where(here, state.agent_dir + 1, 0)
    tiles = atlas[g[..., 0], jnp.clip(g[..., 1], 0, 5), jnp.clip(g[..., 2], 0, 2), slot]  # [W, H, ts, ts, 3]
    return tiles.transpose(1, 2, 0, 3, 4).reshape(h * tile_size, w * tile_size, 3)
