"""Epsilon-greedy exploration for the DDQN: the linear schedule, the optional random skill after a no-op, the pick.

Why the no-op rule (`DDQNConfig.explore_noop`): a skill that cannot run is a one-step no-op that leaves the
state unchanged, so a greedy policy that picks one picks it again in the same state until epsilon breaks the
loop. Where the Q-values are still flat once epsilon has decayed, the replay then fills with unchanged states
and no reward and the values never separate: the seeds of the cpu-preset rows that never learn
(`experiments.replay_probe` on their checkpoints: a MultiRoom-N10-S4 seed whose 50,000 replayed transitions
were all no-ops with no reward, greedy GoTo(door) while facing the closed door it had walked to). With
the rule an env whose last skill did not run draws its next one at random, whatever the representation (the
executor, not Z, says a skill did not run), and acts greedily again once something has changed.
"""

import jax
import jax.numpy as jnp


def schedule(it, decay_iters, start: float, end: float):
    """Epsilon falling linearly from `start` to `end` over `decay_iters` iterations, then flat."""
    frac = jnp.clip(it / jnp.maximum(decay_iters, 1), 0.0, 1.0)
    return start + frac * (end - start)


def after_noop(eps, noop):
    """Per-env epsilon: 1 where the env's last skill was a no-op (bool[n]), else `eps` (a scalar or [n])."""
    return jnp.where(noop, 1.0, eps)


def eps_greedy(k_explore, k_random, q, eps, allowed=None):
    """int32[n]: a uniformly random skill with probability eps (a scalar or one per row), else the greedy one
    (training and evaluation). `allowed` (bool[k] or bool[n, k], may be traced): pick only among these skills,
    greedy and random alike (the zero-shot protocol's ignored skills, the action-mask ablation); a row with
    none allowed picks among all; all True draws exactly what no mask draws."""
    n, k = q.shape
    explore = jax.random.uniform(k_explore, (n,)) < eps
    uniform = jax.random.randint(k_random, (n,), 0, k)
    if allowed is None:
        return jnp.where(explore, uniform, jnp.argmax(q, axis=-1)).astype(jnp.int32)
    allowed = jnp.broadcast_to(jnp.asarray(allowed, bool), q.shape)
    allowed = allowed | ~allowed.any(-1, keepdims=True)
    rand = jnp.where(allowed.all(-1), uniform, jax.random.categorical(k_random, jnp.where(allowed, 0.0, -jnp.inf)))
    return jnp.where(explore, rand, jnp.argmax(jnp.where(allowed, q, -jnp.inf), axis=-1)).astype(jnp.int32)
