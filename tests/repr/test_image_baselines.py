"""Table-top VAE / CPC image encoders (issue 17): shapes, checks, and each loss drops on a small fixed set
of pooled images (the offline fit they train with)."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vfs_jax.repr.fit import OfflineConfig, OfflineFit
from vfs_jax.repr.image_baselines import DIM, ImageBaseline


def _images(n=64, size=8, seed=0):
    """Pooled RGB-D-like images with one bright square each; `next` moves it by one pixel (a skill's move)."""
    rng = np.random.default_rng(seed)
    obs = np.full((n, size, size, 4), 0.1, np.float32)
    nxt = obs.copy()
    for i, (x, y) in enumerate(rng.integers(1, size - 2, (n, 2))):
        obs[i, x:x + 2, y:y + 2, :3] = 0.9
        nxt[i, x + 1:x + 3, y:y + 2, :3] = 0.9
    return {"obs": jnp.asarray(obs), "next": jnp.asarray(nxt)}


def test_checks_and_shapes():
    with pytest.raises(ValueError, match="method must be one of"):
        ImageBaseline("ae")
    with pytest.raises(ValueError, match="dim >= 1"):
        ImageBaseline("vae", dim=0)
    for method in ("vae", "cpc"):
        obj = ImageBaseline(method, size=8, channels=(4,), hidden=16)
        p = obj.init(jax.random.PRNGKey(0))
        chex.assert_shape(obj.embed(p["encoder"], _images(3)["obs"]), (3, DIM))
        chex.assert_shape(obj.embed(p["encoder"], _images(1)["obs"][0]), (DIM,))


@pytest.mark.parametrize("method", ["vae", "cpc"])
def test_each_loss_drops_on_a_fixed_set(method):
    obj = ImageBaseline(method, dim=16, size=8, channels=(8,), hidden=32)
    data = _images()
    fit = OfflineFit(OfflineConfig(batch=32, updates_per_chunk=60, lr=3e-3), obj)
    fs = fit.init(jax.random.PRNGKey(1))
    loss = lambda fs: float(obj.loss(fs.params, {k: v[:32] for k, v in data.items()}, jax.random.PRNGKey(2))[0])
    before = loss(fs)
    fs, m = jax.jit(fit.chunk)(fs, data)
    assert int(m["nan_step"]) == -1
    assert loss(fs) < 0.7 * before, (method, before, loss(fs))
