"""Table-top representation baselines (paper §6, App. A.2, Table 3): a 100-d embedding of the camera image
learned without the skills' values, for the same one-step model and MPC planner as VFS.

- `vae`: a variational autoencoder of the pooled RGB-D image (pixel MSE + beta KL); its mean is the
  embedding.
- `cpc`: InfoNCE (van den Oord et al. 2018) between the embedding of an image and of the image after the
  next skill of the same trajectory, a bilinear score, the batch's other next images as negatives.

Both read the image pooled to `size` x `size` (`experiments.manip_methods.pool`: RGB in [0, 1], depth in
metres), through a small CNN (3x3 convolutions of stride 2, then two dense layers). Each is an objective
for `vfs_jax.repr.fit.OfflineFit` (`init(key)`, `loss(params, batch, key)` over {"obs", "next"}), and
`embed(params["encoder"], img)` is what the planner's model reads.
"""

from dataclasses import dataclass

import flax.linen as nn
import jax
import jax.numpy as jnp

from vfs_jax.nets import Conv3x3
from vfs_jax.repr.baselines import gaussian_latent, info_nce

METHODS = ("vae", "cpc")
DIM = 100  # the paper's table-top embedding size


class ImageEncoderNet(nn.Module):
    """f32[..., out] from f32[..., S, S, C]: stride-2 3x3 convolutions, a dense layer, the output layer."""

    out: int
    channels: tuple[int, ...] = (32, 64)
    hidden: int = 256

    @nn.compact
    def __call__(self, img):
        x = img
        for i, ch in enumerate(self.channels):
            x = nn.relu(Conv3x3(ch, strides=2, name=f"conv{i}")(x))
        x = x.reshape(x.shape[:-3] + (-1,))
        return nn.Dense(self.out, name="out")(nn.relu(nn.Dense(self.hidden, name="fc")(x)))


class ImageDecoderNet(nn.Module):
    """f32[..., S, S, C] from an embedding: two dense layers to the whole pooled image."""

    size: int
    channels_out: int = 4
    hidden: int = 256

    @nn.compact
    def __call__(self, z):
        h = nn.relu(nn.Dense(self.hidden, name="fc")(z))
        x = nn.Dense(self.size * self.size * self.channels_out, name="out")(h)
        return x.reshape(z.shape[:-1] + (self.size, self.size, self.channels_out))


@dataclass(frozen=True)
class ImageBaseline:
    """The VAE or CPC objective over pooled images f32[..., size, size, channels]."""

    method: str = "vae"
    dim: int = DIM
    size: int = 16
    channels_in: int = 4
    channels: tuple[int, ...] = (32, 64)
    hidden: int = 256
    beta: float = 1e-3  # VAE: the KL weight against the per-pixel squared error (summed over the image)

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"ImageBaseline.method must be one of {METHODS}, got {self.method!r}")
        if self.dim < 1 or self.size < 1 or self.beta < 0:
            raise ValueError(f"ImageBaseline needs dim >= 1, size >= 1 and beta >= 0, got {self}")

    @property
    def name(self) -> str:
        return self.method

    @property
    def _enc(self) -> ImageEncoderNet:
        return ImageEncoderNet(2 * self.dim if self.method == "vae" else self.dim, self.channels, self.hidden)

    def init(self, key):
        ke, kd = jax.random.split(key)
        img = jnp.zeros((1, self.size, self.size, self.channels_in))
        p = {"encoder": self._enc.init(ke, img)}
        if self.method == "vae":
            p["decoder"] = ImageDecoderNet(self.size, self.channels_in, self.hidden).init(kd, jnp.zeros((1, self.dim)))
        else:
            p["w"] = jnp.eye(self.dim, dtype=jnp.float32)
        return p

    def embed(self, encoder_params, img) -> jax.Array:
        """f32[..., dim]: the embedding of pooled images (the VAE's mean)."""
        return self._enc.apply(encoder_params, jnp.asarray(img, jnp.float32))[..., : self.dim]

    def loss(self, params, batch, key):
        x = jnp.asarray(batch["obs"], jnp.float32)
        if self.method == "cpc":
            za = self.embed(params["encoder"], x)
            zp = self.embed(params["encoder"], jnp.asarray(batch["next"], jnp.float32))
            loss, acc = info_nce(za, zp, params["w"])
            return loss, {"accuracy": acc}
        z, kl = gaussian_latent(self._enc.apply(params["encoder"], x), self.dim, key)
        recon = ImageDecoderNet(self.size, self.channels_in, self.hidden).apply(params["decoder"], z)
        sq = ((recon - x) ** 2).reshape(x.shape[0], -1).sum(-1).mean()
        return sq + self.beta * kl, {"mse": sq / (self.size * self.size * self.channels_in)}
