"""Table-top critics from the camera: V_o(s) for all 90 MoveANearB skills from one RGB-D image (paper §6).

`ImageCritics` is an `Embed` over `CameraObs` (the collector's and the planner's image: `Env.render`,
rgb uint8 and depth in millimetres), returning f32[..., 90] in [0, 1]: a small flax CNN (stride-2 3x3
convolutions, a dense layer, 90 sigmoid outputs). `StateCritics` is the ablation that reads the
privileged state vector (`Obs.vector`) instead. Both are trained by policy evaluation on the skill
data (`vfs_jax.rl.value_regression`).
"""

from dataclasses import dataclass

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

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
            x = nn.relu(nn.Conv(c, (3, 3), strides=2)(x))
        x = nn.relu(nn.Dense(self.hidden)(x.reshape(-1)))
        return nn.Dense(self.out)(x)


class _MLP(nn.Module):
    hidden: tuple[int, ...]
    out: int

    @nn.compact
    def __call__(self, x):
        for h in self.hidden:
            x = nn.relu(nn.Dense(h)(x))
        return nn.Dense(self.out)(x)


def camera_input(obs: CameraObs) -> jax.Array:
    """f32[S, S, 4]: rgb in [0, 1] and depth in metres."""
    return jnp.concatenate([obs.rgb.astype(jnp.float32) / 255.0, obs.depth[..., None].astype(jnp.float32) / 1000.0], -1)


@dataclass(frozen=True)
class ImageCritics:
    """The 90 skill values from one camera image (any leading dims)."""

    image_size: int = 64
    channels: tuple[int, ...] = (32, 64, 64, 128)
    hidden: int = 256
    dim: int = N_SKILLS

    @property
    def module(self):
        return _CNN(self.channels, self.hidden, self.dim)

    def init(self, key):
        s = self.image_size
        return self.module.init(key, jnp.zeros((s, s, 4)))

    def logits(self, params, obs: CameraObs) -> jax.Array:
        return over_leading(lambda o: self.module.apply(params, camera_input(o)), obs, 2, lambda o: o.depth)

    def __call__(self, params, obs: CameraObs) -> jax.Array:
        return jax.nn.sigmoid(self.logits(params, obs))

    aux_loss = staticmethod(zero_loss)


@dataclass(frozen=True)
class StateCritics:
    """The ablation: the 90 values from the privileged state vector (object positions, presence, held, TCP)."""

    state_dim: int = 53
    hidden: tuple[int, ...] = (256, 256)
    dim: int = N_SKILLS

    @property
    def module(self):
        return _MLP(self.hidden, self.dim)

    def init(self, key):
        return self.module.init(key, jnp.zeros((self.state_dim,)))

    def logits(self, params, obs: jax.Array) -> jax.Array:
        return over_leading(lambda o: self.module.apply(params, o), obs, 1, lambda o: o)

    def __call__(self, params, obs: jax.Array) -> jax.Array:
        return jax.nn.sigmoid(self.logits(params, obs))

    aux_loss = staticmethod(zero_loss)
