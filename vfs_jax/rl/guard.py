"""The learners' NaN guard: an update whose loss or gradients are not finite is never applied.

`finite(loss, grads)` says whether a step may be applied; `keep(ok, new, old)` picks the new pytree
when it may, the old one otherwise. The learners record the first bad step (`nan_step`) so the host
stops with an error that names it (`vfs_jax.run.Run.check_finite`).
"""

import jax
import jax.numpy as jnp
import optax


def finite(loss, grads) -> jax.Array:
    """bool[]: the loss and every gradient leaf are finite."""
    return jnp.isfinite(loss) & jnp.all(jnp.stack([jnp.all(jnp.isfinite(g)) for g in jax.tree.leaves(grads)]))


def keep(ok, new, old):
    """`new` where `ok`, else `old`, leaf by leaf."""
    return jax.tree.map(lambda n, o: jnp.where(ok, n, o), new, old)


def apply(tx, params, opt_state, grads, loss, updates, nan_step):
    """One optax step that is skipped when the loss or a gradient is not finite: (params, opt_state,
    nan_step), nan_step set to `updates` at the first skipped step (it stays -1 while all are finite)."""
    ok = finite(loss, grads)
    upd, opt = tx.update(grads, opt_state, params)
    params = keep(ok, optax.apply_updates(params, upd), params)
    return params, keep(ok, opt, opt_state), jnp.where((nan_step < 0) & ~ok, updates, nan_step)
