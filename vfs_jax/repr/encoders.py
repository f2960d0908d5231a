"""Baseline encoders of the maze observation (paper §5.1, App. A.1): a k-d embedding learned without
the skills' values, behind the same `embed(params, obs)` interface as the critics.

Every encoder reads the `SkillObs` padded with walls to `size` x `size` (25: the largest task), so one
trained on KeyCorridor (16x16) runs on MultiRoom (25x25) unchanged. The cells' (type, colour, state)
are embedded, never fed as floats. `GridEncoder` is the DQN-style body of the Raw baseline and the
encoder of AE / CPC / VAE / CURL: three 3x3 convolutions (strides 1, 2, 2: 25 -> 13 -> 7, kernels that
suit 7x7 to 25x25 grids, where Atari's 8x8 / stride 4 would not) and two dense layers. `GridDecoder`
maps an embedding back to per-cell logits, for the autoencoders.
"""

from dataclasses import dataclass, field

import flax.linen as nn
import jax
import jax.numpy as jnp

from envs.maze import constants as C
from vfs_jax.nets import N_TYPES, Conv3x3, pad_grid
from vfs_jax.repr.base import over_leading, zero_loss
from vfs_jax.vfs import SkillObs

SIZE = 25
# Channels of every conv layer. 16, not 32: on the 2-core CPU a CPC update (batch 128) costs 137 ms at 16 against
# 387 ms at 32 (`python -m experiments.bench_repr`), and the cpu presets must fit their hours.
FEATURES = 16
N_STATES = 4  # the state channel: a door's open / closed / locked, or the agent's direction (0-3)


def padded(obs: SkillObs, size: int = SIZE) -> SkillObs:
    """The observation with its grid padded to size x size with walls (any leading dims)."""
    return SkillObs(image=pad_grid(obs.image, size), carrying=obs.carrying)


VIEWS = ("grid", "egocentric")  # `Encoder.view`: the padded grid as it is, or re-centred on the agent


def egocentric(obs: SkillObs) -> SkillObs:
    """The padded observation (S x S) re-centred on the agent and turned so that it faces +x: a window of S x S
    cells (walls beyond the grid) with the agent at (S // 2, S // 2) and the cell in front at (S // 2 + 1, S // 2).
    A code of it sees where the agent is relative to the layout, not the layout's place on the grid."""
    def one(img):
        s, half = img.shape[0], img.shape[0] // 2
        flat = jnp.argmax((img[..., 0] == C.AGENT).reshape(-1))
        x, y = flat // s, flat % s
        d = img[x, y, 2].astype(jnp.int32)
        wall = jnp.array([C.WALL, C.GREY, 0], img.dtype)
        big = jax.lax.dynamic_update_slice(jnp.broadcast_to(wall, (s + 2 * half, s + 2 * half, 3)), img,
                                           (half, half, 0))
        win = jax.lax.dynamic_slice(big, (x, y, 0), (s, s, 3))
        return jax.lax.switch((4 - d) % 4, [lambda w, k=k: jnp.rot90(w, k, axes=(0, 1)) for k in range(4)], win)

    image = over_leading(one, obs.image, 3, lambda x: x)
    return SkillObs(image=image, carrying=obs.carrying)


def _down(n: int) -> int:
    half = (n + 1) // 2  # a stride-2 SAME convolution: ceil(n / 2)
    return (half + 1) // 2


class CellEmbed(nn.Module):
    """f32[..., W, H, F] from the image's (type, colour, state) indices, plus f32[..., F] for the carried
    object (type, colour)."""

    features: int

    @nn.compact
    def __call__(self, image, carrying):
        f = self.features
        t, col, st = (image[..., i].astype(jnp.int32) for i in range(3))
        cells = (nn.Embed(N_TYPES, f, name="type")(t) + nn.Embed(C.NUM_COLORS, f, name="colour")(col)
                 + nn.Embed(N_STATES, f, name="state")(st))
        carry = (nn.Embed(N_TYPES, f, name="carry_type")(carrying[..., 0].astype(jnp.int32))
                 + nn.Embed(C.NUM_COLORS, f, name="carry_colour")(carrying[..., 1].astype(jnp.int32)))
        return cells, carry


class GridEncoder(nn.Module):
    """f32[..., out] from a padded observation: cell embedding, 3 convolutions, 2 dense layers."""

    out: int = 13
    features: int = FEATURES
    hidden: int = 256

    @nn.compact
    def __call__(self, image, carrying):
        cells, carry = CellEmbed(self.features, name="embed")(image, carrying)
        h = nn.relu(Conv3x3(self.features, name="conv0")(cells))
        h = nn.relu(Conv3x3(self.features, strides=2, name="conv1")(h))
        h = nn.relu(Conv3x3(self.features, strides=2, name="conv2")(h))
        h = h.reshape(h.shape[:-3] + (-1,))
        h = nn.relu(nn.Dense(self.hidden, name="fc0")(jnp.concatenate([h, carry], axis=-1)))
        return nn.Dense(self.out, name="fc1")(h)


class GridDecoder(nn.Module):
    """Per-cell logits of (type, colour, state) [..., size, size, N_TYPES + NUM_COLORS + N_STATES] and of the
    carried (type, colour) [..., N_TYPES + NUM_COLORS] from an embedding: the encoder's shape reversed."""

    size: int = SIZE
    features: int = FEATURES
    hidden: int = 256

    @nn.compact
    def __call__(self, z):
        s, f = _down(self.size), self.features
        h = nn.relu(nn.Dense(self.hidden, name="fc0")(z))
        carry = nn.Dense(N_TYPES + C.NUM_COLORS, name="carry")(h)
        h = nn.relu(nn.Dense(s * s * f, name="fc1")(h)).reshape(z.shape[:-1] + (s, s, f))
        h = jnp.repeat(jnp.repeat(h, 4, axis=-3), 4, axis=-2)[..., : self.size, : self.size, :]
        h = nn.relu(Conv3x3(f, name="conv0")(h))
        cells = Conv3x3(N_TYPES + C.NUM_COLORS + N_STATES, name="conv1")(h)
        return cells, carry


@dataclass(frozen=True)
class Encoder:
    """A trained `GridEncoder` as an `Embed`: `dim` outputs per observation of any grid up to `size`.
    `params` are the encoder module's own (the "encoder" entry of a baseline's parameters)."""

    dim: int = 13
    size: int = SIZE
    features: int = FEATURES
    hidden: int = 256
    view: str = "grid"  # `VIEWS`: what the convolutions read of the padded observation
    net: GridEncoder = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.dim < 1 or self.size < 1:
            raise ValueError(f"Encoder needs dim >= 1 and size >= 1, got dim={self.dim}, size={self.size}")
        if self.view not in VIEWS:
            raise ValueError(f"Encoder.view must be one of {VIEWS}, got {self.view!r}")
        object.__setattr__(self, "net", GridEncoder(self.dim, self.features, self.hidden))

    def init(self, key: jax.Array):
        img = jnp.zeros((1, self.size, self.size, 3), jnp.uint8)
        return self.net.init(key, img, jnp.zeros((1, 2), jnp.uint8))

    def __call__(self, params, obs: SkillObs) -> jax.Array:
        o = padded(obs, self.size)
        if self.view == "egocentric":
            o = egocentric(o)
        return self.net.apply(params, o.image, o.carrying)

    aux_loss = staticmethod(zero_loss)


@dataclass(frozen=True)
class Concat:
    """Z(s) beside another embedding (the appendix's VFS + X rows): [Z, X].

    With a frozen `x` the params are (z_params, x_params). With an online `x` (Raw, VAE, CURL: trained
    with the DDQN) the params are x's alone, `z_params` stay fixed inside (no gradient reaches them), and
    x's auxiliary loss is this embedding's."""

    z: object
    x: object
    z_params: object = field(default=(), compare=False)  # Z's params when `x` is online

    @property
    def dim(self) -> int:
        return self.z.dim + self.x.dim

    @property
    def online(self) -> bool:
        return bool(getattr(self.x, "online", False))

    @property
    def aux_weight(self) -> float:
        return getattr(self.x, "aux_weight", 0.0)

    def init(self, key: jax.Array):
        kz, kx = jax.random.split(key)
        if self.online:
            return self.x.init(kx)
        return self.z.init(kz), self.x.init(kx)

    def _parts(self, params):
        return (self.z_params, params) if self.online else params

    def __call__(self, params, obs: SkillObs) -> jax.Array:
        zp, xp = self._parts(params)
        z = jax.lax.stop_gradient(self.z(zp, obs).astype(jnp.float32))
        return jnp.concatenate([z, self.x(xp, obs).astype(jnp.float32)], axis=-1)

    def aux_loss(self, params, obs: SkillObs, key) -> jax.Array:
        return self.x.aux_loss(self._parts(params)[1], obs, key) if self.online else zero_loss(params, obs, key)
