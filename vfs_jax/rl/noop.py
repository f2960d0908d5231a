"""The DDQN's exact no-op targets (`DDQNConfig.noop_targets`, `noop_augment`, `noop_achieved`): a skill the
critic gate stops at s is a one-step no-op there (s' = s, r = 0, not terminated, one decision), so its
Double-DQN target is known without running it, and every sampled state can train Q(s, o) of all such skills.

The gate reads the skills' own critics: from the DDQN's input where that holds Z(s) (VFS, VFS + a frozen
encoder), else from the critics run apart (`Trainer.critics`), whose mask the replay then keeps beside the
observation (its key "g"). Functions take the `Trainer` whose Q-network, gate and discount they read.
"""

import jax
import jax.numpy as jnp

from vfs_jax.rl.targets import ddqn_targets


def mask(tr, z):
    """bool[..., k]: the skills with an exact no-op outcome at skill values `z` (the first k entries): those
    the gate stops (at or below `gate_lo`), with `noop_achieved` also those read as achieved (>= `gate_hi`)."""
    gated = ~tr._above_gate(z)
    if tr.cfg.noop_achieved:
        gated = gated | (z[..., : len(tr.library)] >= jnp.asarray(tr.gate_hi, jnp.float32))
    return gated


def loss(tr, target, x, q, gamma, gated=None):
    """The mean loss of one synthetic transition per skill of `gated` (bool[B, k]; default `mask(tr, x)`, which
    needs Z in x) at each replay input `x`: its Double-DQN target is the discounted value of x itself. It is
    added to the TD loss as its own mean: averaged together, the ~8 gated skills of a state outweighed the real
    transition 8 to 1 and KC7 hardly learned in 40 chunks (session 33). `q` is each head's online Q(x, .),
    [B, heads, k] (or [B, k]: one head): the argmax of their mean picks the action the target net values
    (`Trainer.q_bootstrap`), and every head regresses on that target."""
    gated = mask(tr, x) if gated is None else gated
    q = q if q.ndim == 3 else q[:, None]
    n = q.shape[0]
    one = tr._discount(jnp.ones((n,), jnp.int32), gamma)
    y0 = ddqn_targets(jax.lax.stop_gradient(q.mean(1)), tr.q_bootstrap(target, x), jnp.zeros((n,)), one,
                      jnp.zeros((n,), bool), tr.runnable(None if tr.online else x))
    per0 = tr._per_error(q - jax.lax.stop_gradient(y0)[:, None, None])
    return jnp.where(gated[:, None], per0, 0.0).sum() / jnp.maximum(gated.sum() * q.shape[1], 1)


def gated_copy(tr, z, key):
    """`noop_augment`'s states: z with each skill value, with probability `noop_augment`, redrawn uniformly
    below its gate (so the gate stops that skill there, and the skill's outcome is again an exact no-op), and
    each other value, with probability `noop_augment_up`, redrawn uniformly in [gate, 1]. Needs Z in z."""
    k, c = len(tr.library), tr.cfg
    k_pick, k_val = jax.random.split(key)
    lo = jnp.zeros(k) if tr.gate_lo is None else jnp.asarray(tr.gate_lo, jnp.float32)
    shape = z[..., :k].shape
    u = jax.random.uniform(k_pick, shape)
    v = jax.random.uniform(k_val, shape)
    below = u < c.noop_augment
    up = ~below & (u < c.noop_augment + (1 - c.noop_augment) * c.noop_augment_up)
    out = jnp.where(below, v * lo, jnp.where(up, lo + v * (1 - lo), z[..., :k]))
    return z.at[..., :k].set(out)
