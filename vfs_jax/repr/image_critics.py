"""Table-top critics from the camera: V_o(s) for all 90 MoveANearB skills from one RGB-D image (paper §6).

`ImageCritics` is an `Embed` over `CameraObs` (the collector's and the planner's image: `Env.render`,
rgb uint8 and depth in millimetres), returning f32[..., 90] in [0, 1]: a small flax CNN with 90 sigmoid
outputs, read out by per-object keypoints and a pair MLP (`head="keypoints"`), or by a dense layer over
the feature map (`head="dense"`; on 32k training transitions it fit the training scenes and not the
held-out ones: held-relation error 0.17 train, 0.33 held out). `StateCritics` is the ablation that reads the
privileged state vector (`Obs.vector`) instead. Both are trained by policy evaluation on the skill
data (`vfs_jax.rl.value_regression`). The convolutions are `nets.Conv3x3` (matrix products: XLA:CPU
runs a convolution's gradient inside a training `lax.scan` ~17x slower).
"""

from dataclasses import dataclass

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from vfs_jax.nets import MLP, Conv3x3
from vfs_jax.repr.base import over_leading, zero_loss

N_SKILLS = 90


@struct.dataclass
class CameraObs:
    rgb: jax.Array  # uint8[..., S, S, 3]
    depth: jax.Array  # uint16[..., S, S], millimetres (0: nothing hit)


class _CNN(nn.Module):
    channels: tuple[int, ...]
    hidden: int
    out: int

    @nn.compact
    def __call__(self, x):
        for c in self.channels:
            x = nn.relu(Conv3x3(c, strides=2)(x))
        x = nn.relu(nn.Dense(self.hidden)(x.reshape(-1)))
        return nn.Dense(self.out)(x)


class _Keypoints(nn.Module):
    """Object-centric head: per-object spatial-softmax keypoints (Levine et al. 2016) and presence from
    the 16x16 feature map of a CNN, then one small MLP shared by all 90 ordered pairs (A, B) over the two
    keypoints' offset and distance, both presences and learned object embeddings (which carry the
    objects' sizes). Whether A is near B is a function of where the two are, so this head generalises
    from fewer scenes than a dense layer over the whole map. Returns (90 logits, the attention logits
    [cells, n], presence logits [n]); the last two can be supervised (`ImageCritics.supervision`)."""

    channels: tuple[int, ...]
    hidden: int
    n_objects: int = 10
    absolute: bool = False

    @nn.compact
    def __call__(self, x):
        size = x.shape[0]
        for i, c in enumerate(self.channels):
            x = nn.relu(Conv3x3(c, strides=2 if i < 2 else 1)(x))  # 64x64 -> 16x16 maps
        w, h, _ = x.shape
        logit = nn.Dense(self.n_objects, name="where")(x).reshape(w * h, self.n_objects)
        att = jax.nn.softmax(logit, axis=0)
        pos = att.T @ cell_centres(w, size)  # [n, 2]: (row, column) in [-1, 1]
        feat = att.T @ x.reshape(w * h, -1)  # [n, C]: the features where each object is
        present = nn.Dense(1, name="present")(jnp.concatenate([feat, logit.max(0)[:, None]], -1))  # [n, 1]
        return _Pairs(self.hidden, self.n_objects, self.absolute)(pos * w, present), logit, present[:, 0]


def cell_centres(cells: int, size: int) -> jax.Array:
    """f32[cells * cells, 2]: the (row, column) image coordinates in [-1, 1] (first to last pixel centre)
    of the centres of a cells x cells feature map over a size x size image, row major."""
    c = ((jnp.arange(cells) + 0.5) * size / cells - 0.5) / (size - 1) * 2 - 1
    r, q = jnp.meshgrid(c, c, indexing="ij")
    return jnp.stack([r.reshape(-1), q.reshape(-1)], -1)


class _Pairs(nn.Module):
    """One small MLP shared by all 90 ordered pairs (A, B): A - B offset and distance (in the units of
    `pos`), each object's features and a learned embedding per object (which carries its size); with
    `absolute`, both positions too (an image offset between objects of different heights depends on where
    they are in the frame: the camera's perspective)."""

    hidden: int
    n_objects: int = 10
    absolute: bool = False

    @nn.compact
    def __call__(self, pos, feats):
        a, b = _pairs(self.n_objects)
        emb = nn.Embed(self.n_objects, 8, name="object")(jnp.arange(self.n_objects))
        d = pos[a] - pos[b]
        where = [pos[a], pos[b]] if self.absolute else []
        z = jnp.concatenate([d, jnp.linalg.norm(d, axis=-1, keepdims=True), *where, feats[a], feats[b], emb[a],
                             emb[b]], -1)
        z = nn.relu(nn.Dense(self.hidden, name="pair0")(z))
        z = nn.relu(nn.Dense(self.hidden, name="pair1")(z))
        return nn.Dense(1, name="value")(z)[:, 0]  # [90] logits, skill order (A major)


class _StatePairs(nn.Module):
    """The state ablation with the same pair head: positions (cm), presence and 'in the cup' per object."""

    hidden: int
    n_objects: int = 10

    @nn.compact
    def __call__(self, v):
        n = self.n_objects
        pos = v[: 3 * n].reshape(n, 3) * 100.0
        feats = jnp.stack([v[3 * n: 4 * n], v[4 * n: 5 * n]], -1)
        return _Pairs(self.hidden, n)(pos, feats)


def _pairs(n: int):
    """(A, B) index arrays of the n * (n - 1) ordered pairs in skill order (skill = (n - 1) * A + j)."""
    a = [i for i in range(n) for j in range(n) if j != i]
    b = [j for i in range(n) for j in range(n) if j != i]
    return jnp.asarray(a), jnp.asarray(b)


def camera_input(obs: CameraObs) -> jax.Array:
    """f32[S, S, 4]: rgb in [0, 1] and depth in metres."""
    return jnp.concatenate([obs.rgb.astype(jnp.float32) / 255.0, obs.depth[..., None].astype(jnp.float32) / 1000.0], -1)


@dataclass(frozen=True)
class ImageCritics:
    """The 90 skill values from one camera image (any leading dims)."""

    image_size: int = 64
    channels: tuple[int, ...] = (32, 64, 64, 128)
    hidden: int = 256
    head: str = "keypoints"  # "keypoints" (object-centric, the default) or "dense" (a dense layer over the map)
    absolute: bool = False  # keypoint head: the pair MLP also reads both keypoints' image positions
    dim: int = N_SKILLS

    def __post_init__(self):
        if self.head not in ("keypoints", "dense"):
            raise ValueError(f"ImageCritics.head must be 'keypoints' or 'dense', got {self.head!r}")

    @property
    def module(self):
        if self.head == "keypoints":
            return _Keypoints(self.channels, self.hidden, absolute=self.absolute)
        return _CNN(self.channels, self.hidden, self.dim)

    def init(self, key):
        s = self.image_size
        return self.module.init(key, jnp.zeros((s, s, 4)))

    def _apply(self, params, obs: CameraObs):
        out = over_leading(lambda o: self.module.apply(params, camera_input(o)), obs, 2, lambda o: o.depth)
        return out if self.head == "keypoints" else (out, None, None)

    def logits(self, params, obs: CameraObs) -> jax.Array:
        return self._apply(params, obs)[0]

    def keypoints(self, params, obs: CameraObs) -> tuple[jax.Array, jax.Array]:
        """(f32[..., n, 2] each object's keypoint, (row, column) in [-1, 1] as `envs.manip.render.project`;
        f32[..., n] its presence logit): what the keypoint head reads, for diagnostics."""
        if self.head != "keypoints":
            raise ValueError("ImageCritics.keypoints needs head='keypoints'")
        _, logit, present = self._apply(params, obs)
        _, grid = self._grid(logit)
        return jnp.einsum("...cn,cd->...nd", jax.nn.softmax(logit, axis=-2), grid), present

    def _grid(self, logit):
        """(cells per side, f32[cells^2, 2] their centres) of the keypoint head's attention logits [..., cells^2, n]."""
        cells = int(round(logit.shape[-2] ** 0.5))
        return cells, cell_centres(cells, self.image_size)

    def supervision(self, params, obs: CameraObs, where: jax.Array) -> jax.Array:
        """The optional auxiliary loss of the keypoint head, used in training only (the critics still read
        only the image): `where` f32[..., n, 3] holds each object's (row, column) in the image ([-1, 1],
        `envs.manip.render.project` of the privileged positions) and whether it is on the table. The loss is
        the cross-entropy of each present object's attention against a Gaussian bump (0.6 cells) at its
        true cell, plus the cross-entropy of presence."""
        if self.head != "keypoints":
            raise ValueError("ImageCritics.supervision needs head='keypoints'")
        _, logit, present = self._apply(params, obs)  # [..., cells, n], [..., n]
        cells, grid = self._grid(logit)  # grid [cells^2, 2]
        d2 = ((where[..., None, :, :2] - grid[:, None]) ** 2).sum(-1)  # [..., cells^2, n]
        sigma = 0.6 * 2.0 / cells
        bump = jax.nn.softmax(-d2 / (2 * sigma ** 2), axis=-2)
        on = where[..., 2]
        ce = -(bump * jax.nn.log_softmax(logit, axis=-2)).sum(-2)  # [..., n]
        att = (ce * on).sum() / jnp.maximum(on.sum(), 1.0)
        return att + optax.sigmoid_binary_cross_entropy(present, on).mean()

    def __call__(self, params, obs: CameraObs) -> jax.Array:
        return jax.nn.sigmoid(self.logits(params, obs))

    def gated(self, params, obs: CameraObs) -> jax.Array:
        """The values with the skill semantics' zero imposed: V_ab = 0 exactly where the presence head
        (keypoint head only) reads A or B off the table (logit < 0), the values elsewhere. Training is
        unchanged; this is a read-out (the `VFS gated` ablation of `experiments.manip_methods`)."""
        if self.head != "keypoints":
            raise ValueError("ImageCritics.gated needs head='keypoints' (its presence head)")
        logit, _, present = self._apply(params, obs)
        a, b = _pairs(present.shape[-1])
        on = present > 0
        return jax.nn.sigmoid(logit) * (on[..., a] & on[..., b])

    aux_loss = staticmethod(zero_loss)


@dataclass(frozen=True)
class StateCritics:
    """The ablation: the 90 values from the privileged state vector (`Obs.vector`: object positions,
    presence, held, TCP), by the same pair head as the image critics (`head="pairs"`) or an MLP."""

    state_dim: int = 53
    hidden: tuple[int, ...] = (256, 256)
    head: str = "pairs"
    dim: int = N_SKILLS

    def __post_init__(self):
        if self.head not in ("pairs", "mlp"):
            raise ValueError(f"StateCritics.head must be 'pairs' or 'mlp', got {self.head!r}")

    @property
    def module(self):
        if self.head == "pairs":
            return _StatePairs(self.hidden[0])
        return MLP(self.hidden, self.dim)

    def init(self, key):
        return self.module.init(key, jnp.zeros((self.state_dim,)))

    def logits(self, params, obs: jax.Array) -> jax.Array:
        return over_leading(lambda o: self.module.apply(params, o), obs, 1, lambda o: o)

    def __call__(self, params, obs: jax.Array) -> jax.Array:
        return jax.nn.sigmoid(self.logits(params, obs))

    aux_loss = staticmethod(zero_loss)
