"""Offline training of a baseline encoder (AE, CPC) on observation transitions held in memory, in the
PureJaxRL shape: `init(key) -> FitState`, `chunk(state, data) -> (state, metrics)`, a `lax.scan` of
Adam updates on uniform minibatches, NaN-guarded (`vfs_jax.rl.guard`)."""

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from vfs_jax.rl import guard, minibatch
from vfs_jax.rl.minibatch import FitState
from vfs_jax.rl.value_regression import FitConfig


@dataclass(frozen=True)
class OfflineConfig(FitConfig):
    """The minibatch fit's settings (`vfs_jax.rl.value_regression.FitConfig`, its checks) with this fit's
    defaults; `aux_weight` is unused here."""

    batch: int = 128
    max_grad_norm: float = 10.0


@dataclass(frozen=True)
class OfflineFit:
    cfg: OfflineConfig
    objective: object  # `vfs_jax.repr.baselines.AE` / `CPC`: init(key), loss(params, batch, key)

    def _tx(self):
        return minibatch.adam(self.cfg.lr, self.cfg.max_grad_norm, self.cfg.decay_steps)

    def init(self, key) -> FitState:
        return minibatch.init(self._tx(), self.objective.init, key)

    def update(self, fs: FitState, data: dict):
        key, k_idx, k_loss = jax.random.split(fs.key, 3)
        n = jax.tree.leaves(data)[0].shape[0]
        idx = jax.random.randint(k_idx, (self.cfg.batch,), 0, n)
        batch = jax.tree.map(lambda x: x[idx], data)
        (loss, m), grads = jax.value_and_grad(self.objective.loss, has_aux=True)(fs.params, batch, k_loss)
        params, opt, nan = guard.apply(self._tx(), fs.params, fs.opt_state, grads, loss, fs.updates, fs.nan_step)
        return fs.replace(params=params, opt_state=opt, key=key, updates=fs.updates + 1, nan_step=nan), \
            {"loss": loss, **m}

    def chunk(self, fs: FitState, data: dict):
        """`updates_per_chunk` updates; metrics are their means, with `nan_step` and `updates`."""
        fs, ms = jax.lax.scan(lambda s, _: self.update(s, data), fs, None, length=self.cfg.updates_per_chunk)
        return fs, {**jax.tree.map(jnp.mean, ms), "nan_step": fs.nan_step, "updates": fs.updates}
