"""Bit-packed pose sets for the oracle BFS: a set of (x, y, dir) poses as uint32[4, H], bit x of word
[d, y] set when (x, y, d) is in the set. One BFS round over a 25x25 grid is then ~100 word shifts
and ORs instead of a min-plus relaxation over 2,500 int32 distances. Grids must be at most 32 wide.
"""

import jax
import jax.numpy as jnp

WORD = 32


def check_width(width: int) -> None:
    if width > WORD:
        raise ValueError(f"bit-packed poses need a grid at most {WORD} cells wide, got width {width}")


def pack(mask: jax.Array) -> jax.Array:
    """bool[W, H, 4] (or bool[W, H], giving uint32[H]) -> the packed words."""
    check_width(mask.shape[0])
    bits = jnp.left_shift(jnp.uint32(1), jnp.arange(mask.shape[0], dtype=jnp.uint32))
    words = jnp.sum(jnp.where(mask, bits.reshape((-1,) + (1,) * (mask.ndim - 1)), jnp.uint32(0)), axis=0,
                    dtype=jnp.uint32)
    return words.T if mask.ndim == 3 else words


def single(width: int, height: int, pos: jax.Array, direction: jax.Array) -> jax.Array:
    """uint32[4, H]: the set holding one pose."""
    check_width(width)
    word = jnp.left_shift(jnp.uint32(1), pos[0].astype(jnp.uint32))
    return jnp.zeros((4, height), jnp.uint32).at[direction, pos[1]].set(word)


def contains(words: jax.Array, pos: jax.Array, direction: jax.Array) -> jax.Array:
    """Whether pose (pos, direction) is in the set; `words` may carry leading axes (one answer each)."""
    w = words[..., direction, pos[1]]
    return (jnp.right_shift(w, pos[0].astype(jnp.uint32)) & jnp.uint32(1)) == 1


def _turns(v):
    return jnp.roll(v, 1, axis=-2) | jnp.roll(v, -1, axis=-2)


def _rows_down(r):  # out[y] = r[y - 1]
    return jnp.concatenate([jnp.zeros_like(r[..., :1]), r[..., :-1]], -1)


def _rows_up(r):  # out[y] = r[y + 1]
    return jnp.concatenate([r[..., 1:], jnp.zeros_like(r[..., :1])], -1)


def successors(v: jax.Array, passable: jax.Array) -> jax.Array:
    """The poses one action (left, right, forward into a passable cell) from the set `v`, and `v` itself."""
    fwd = jnp.stack([jnp.left_shift(v[0], 1), _rows_down(v[1]), jnp.right_shift(v[2], 1), _rows_up(v[3])])
    return v | _turns(v) | (fwd & passable)


def predecessors(v: jax.Array, passable: jax.Array, width: int) -> jax.Array:
    """The poses from which one action reaches the set `v`, and `v` itself."""
    entered = v & passable  # forward can only end on a passable cell
    full = jnp.uint32((1 << width) - 1)
    back = jnp.stack([jnp.right_shift(entered[0], 1), _rows_up(entered[1]),
                      jnp.left_shift(entered[2], 1) & full, _rows_down(entered[3])])
    return v | _turns(v) | back


def first_hits(start: jax.Array, passable: jax.Array, targets: jax.Array, rounds: int, miss) -> jax.Array:
    """int32[M]: for each target set targets[m] (uint32[M, 4, H]), the fewest actions from the pose set
    `start` to any pose of it, or `miss` when more than `rounds` are needed. One forward BFS serves all M."""
    def hit(v):
        return jnp.any((v[None] & targets) != 0, axis=(1, 2))

    def body(r, c):
        v, dist = c
        v = successors(v, passable)
        return v, jnp.where((dist == miss) & hit(v), r, dist)

    dist0 = jnp.where(hit(start), 0, miss).astype(jnp.int32)
    return jax.lax.fori_loop(1, rounds + 1, body, (start, dist0))[1]


def distance_layers(launch: jax.Array, passable: jax.Array, width: int, rounds: int) -> jax.Array:
    """uint32[rounds + 1, 4, H]: layer r holds the poses within r actions of the set `launch`
    (a reverse BFS). `distance` reads a pose's distance off it."""
    def body(v, _):
        nxt = predecessors(v, passable, width)
        return nxt, nxt

    return jnp.concatenate([launch[None], jax.lax.scan(body, launch, None, length=rounds)[1]], 0)


def distance(layers: jax.Array, pos: jax.Array, direction: jax.Array) -> jax.Array:
    """int32: the first layer holding the pose (len(layers) when none does)."""
    inside = contains(layers, pos, direction)
    return jnp.sum(~inside).astype(jnp.int32)
