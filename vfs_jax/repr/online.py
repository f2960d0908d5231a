"""Online maze baselines (paper §5.1, App. A.1): encoders trained together with the Double DQN, by its TD
loss plus an auxiliary objective. The DDQN (`Trainer.online`) keeps their params in `params["repr"]`,
holds uint8 observations in replay, and adds `aux_weight * aux_loss(params, obs, key)` to its loss.

- `raw`: the DQN-style network on the observation itself (`GridEncoder`: 3 convolutions + 2 dense layers
  into the same Q-MLP), no auxiliary loss: the Raw Observations row.
- `vae`: a variational autoencoder whose mean is the embedding, its ELBO (cell reconstruction + beta KL)
  the auxiliary loss, in the manner of Yarats et al. 2019 (the encoder also takes the TD gradients).
- `curl`: CURL (Srinivas et al. 2020): InfoNCE between two random shifts of the same observation (the grid
  padded with walls and cropped back), a bilinear score; keys from the same encoder with the gradient
  stopped (CURL uses a momentum copy; documented deviation).
"""

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp

from vfs_jax.nets import pad_grid
from vfs_jax.repr.baselines import gaussian_latent, info_nce, reconstruction_loss
from vfs_jax.repr.encoders import SIZE, Encoder, GridDecoder, padded
from vfs_jax.vfs import SkillObs

KINDS = ("raw", "vae", "curl")


def random_shift(obs: SkillObs, key, pad: int) -> SkillObs:
    """Each observation's grid shifted by up to `pad` cells in x and y (padded with walls, cropped back)."""
    img = obs.image
    n, w, h = img.shape[0], img.shape[-3], img.shape[-2]
    big = jnp.roll(pad_grid(img, max(w, h) + 2 * pad), (pad, pad), axis=(-3, -2))  # walls on every side
    off = jax.random.randint(key, (n, 2), 0, 2 * pad + 1)
    crop = jax.vmap(lambda g, o: jax.lax.dynamic_slice(g, (o[0], o[1], 0), (w, h, 3)))(big, off)
    return SkillObs(image=crop, carrying=obs.carrying)


@dataclass(frozen=True)
class OnlineEncoder:
    """An `Embed` trained with the DDQN: `kind` one of KINDS; `dim` the embedding size (13: the paper's 1x)."""

    kind: str = "raw"
    dim: int = 13
    size: int = SIZE
    aux_weight: float = 1.0
    beta: float = 1e-3  # VAE: weight of the KL term against the per-cell reconstruction
    shift: int = 2  # CURL: the largest random shift, in cells
    enc: Encoder = field(init=False, repr=False, compare=False)  # the body, with 2 x dim outputs for the VAE
    online = True

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"OnlineEncoder.kind must be one of {KINDS}, got {self.kind!r}")
        if self.dim < 1 or self.aux_weight < 0 or self.beta < 0 or self.shift < 0:
            raise ValueError(f"OnlineEncoder needs dim >= 1 and aux_weight, beta, shift >= 0, got {self}")
        object.__setattr__(self, "enc", Encoder(2 * self.dim if self.kind == "vae" else self.dim, self.size))

    def init(self, key):
        ke, kx = jax.random.split(key)
        p = {"encoder": self.enc.init(ke)}
        if self.kind == "vae":
            p["decoder"] = GridDecoder(self.size).init(kx, jnp.zeros((1, self.dim)))
        if self.kind == "curl":
            p["w"] = jnp.eye(self.dim, dtype=jnp.float32)
        return p

    def __call__(self, params, obs: SkillObs) -> jax.Array:
        return self.enc(params["encoder"], obs)[..., : self.dim]  # the VAE's mean; the others' whole output

    def aux_loss(self, params, obs: SkillObs, key) -> jax.Array:
        if self.kind == "raw":
            return jnp.float32(0.0)
        if self.kind == "vae":
            z, kl = gaussian_latent(self.enc(params["encoder"], obs), self.dim, key)
            cells, carry = GridDecoder(self.size).apply(params["decoder"], z)
            return reconstruction_loss(cells, carry, padded(obs, self.size)) + self.beta * kl
        k1, k2 = jax.random.split(key)
        o = padded(obs, self.size)
        q = self(params, random_shift(o, k1, self.shift))
        k = jax.lax.stop_gradient(self(params, random_shift(o, k2, self.shift)))
        return info_nce(q, k, params["w"])[0]
