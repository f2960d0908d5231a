"""The one interface between a representation and a learner: `embed(params, obs) -> f32[..., k]`.

Oracle critics (params `()`), learned critics and the baseline encoders all satisfy `Embed`. The
parameters are a pytree argument, never state inside the (static, hashable) embed object, so one
compiled learner serves every representation and gradients can flow into online encoders.
"""

from typing import Any, Callable, Protocol

import jax
import jax.numpy as jnp

Params = Any


class Embed(Protocol):
    """A representation: `dim` outputs per observation, any leading batch dims."""

    dim: int

    def init(self, key: jax.Array) -> Params: ...

    def __call__(self, params: Params, obs: Any) -> jax.Array: ...

    def aux_loss(self, params: Params, batch: Any, key: jax.Array) -> jax.Array:
        """An auxiliary loss for online training (0 for frozen representations)."""
        ...


def over_leading(fn: Callable, tree: Any, trailing: int, leaf: Callable[[Any], jax.Array]) -> Any:
    """Apply `fn` (written for one item) to `tree` with any leading dims: `leaf(tree)` is a reference
    array whose last `trailing` dims belong to one item."""
    batch = leaf(tree).shape[:leaf(tree).ndim - trailing]
    if not batch:
        return fn(tree)
    flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[len(batch):]), tree)
    out = jax.vmap(fn)(flat)
    return jax.tree.map(lambda y: y.reshape(batch + y.shape[1:]), out)


def zero_loss(*_) -> jax.Array:
    return jnp.float32(0.0)
