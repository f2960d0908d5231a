"""The Double-DQN target (van Hasselt et al. 2016) and the n-step transitions it bootstraps from."""

import jax
import jax.numpy as jnp


def ddqn_targets(q_next_online, q_next_target, reward, discount, terminated, mask=None):
    """Double DQN: the online net picks argmax_a Q(z', a), the target net values it; no bootstrap
    through termination. `discount` is per transition (gamma or gamma ** k)."""
    if mask is not None:
        q_next_online = jnp.where(mask, q_next_online, -jnp.inf)
    a_star = jnp.argmax(q_next_online, axis=-1)
    v_next = jnp.take_along_axis(q_next_target, a_star[..., None], axis=-1)[..., 0]
    return reward + discount * (1.0 - terminated.astype(jnp.float32)) * v_next


def n_step_batch(win: dict, disc: jax.Array) -> dict:
    """One n-step transition per window of consecutive transitions (leaves [B, n, ...]; `disc` [B, n] is each
    transition's discount): the discounted sum of rewards up to the window's end or the first episode end
    (terminated or truncated), and from there z2, `term` and the product of discounts to bootstrap with. A
    window's no-op mask "g" (`vfs_jax.rl.noop`), where the replay keeps one, is its first state's."""
    end = win["term"] | win["trunc"]
    alive = jnp.cumprod(jnp.concatenate([jnp.ones_like(end[:, :1]), ~end[:, :-1]], axis=1), axis=1).astype(bool)
    before = jnp.cumprod(jnp.concatenate([jnp.ones_like(disc[:, :1]), disc[:, :-1]], axis=1), axis=1)
    last = alive.sum(1) - 1
    at = lambda x: jnp.take_along_axis(x, last.reshape((-1,) + (1,) * (x.ndim - 1)), axis=1)[:, 0]
    return {"z": jax.tree.map(lambda x: x[:, 0], win["z"]), "a": win["a"][:, 0],
            "r": (alive * before * win["r"]).sum(1), "z2": jax.tree.map(at, win["z2"]), "term": at(win["term"]),
            "disc": at(before * disc), **({"g": win["g"][:, 0]} if "g" in win else {})}
