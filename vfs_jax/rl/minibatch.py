"""Minibatch regression on a dataset held in memory, shared by the table-top critic fit and the one-step
models: the fit state, Adam with gradient clipping, and one NaN-guarded step on a uniform minibatch."""

import jax
import jax.numpy as jnp
import optax
from flax import struct

from vfs_jax.rl import guard


@struct.dataclass
class FitState:
    params: dict
    opt_state: optax.OptState
    key: jax.Array
    updates: jax.Array
    nan_step: jax.Array  # the first update skipped for a non-finite loss (-1: none)


def adam(lr: float, max_grad_norm: float, decay_steps: int = 0):
    """Adam after global-norm clipping; with `decay_steps` > 0 the step size follows a cosine from `lr` to
    zero over that many updates (then stays at zero), else it is constant."""
    rate = optax.cosine_decay_schedule(lr, decay_steps) if decay_steps > 0 else lr
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.adam(rate))


def init(tx, init_params, key) -> FitState:
    """`init_params(key)` for the network, the rest of the key kept for the minibatches."""
    k, key = jax.random.split(key)
    params = init_params(k)
    return FitState(params, tx.init(params), key, jnp.int32(0), jnp.int32(-1))


def step(tx, fs: FitState, loss_fn, n: int, batch: int, arrays: tuple, has_aux: bool = False):
    """One update of `loss_fn(params, *minibatch)` on `batch` rows drawn uniformly from the n rows of each
    pytree in `arrays` (None entries stay None): (state, loss or (loss, aux))."""
    key, k = jax.random.split(fs.key)
    idx = jax.random.randint(k, (batch,), 0, n)
    mb = [jax.tree.map(lambda x: x[idx], a) for a in arrays]
    out, grads = jax.value_and_grad(loss_fn, has_aux=has_aux)(fs.params, *mb)
    loss = out[0] if has_aux else out
    params, opt, nan = guard.apply(tx, fs.params, fs.opt_state, grads, loss, fs.updates, fs.nan_step)
    return fs.replace(params=params, opt_state=opt, key=key, updates=fs.updates + 1, nan_step=nan), out
