"""Batched auto-reset for rollouts: finished episodes restart from a pool of pre-generated layouts.

Generating a MultiRoom or KeyCorridor layout runs rejection loops; under `vmap` every step would pay
the slowest layout of the batch. `AutoReset(mode="pool")` instead draws a finished env's next layout
from a pool of `pool_size` layouts and, every `period` steps, regenerates `refresh` pool entries inside
the same compiled step (a `lax.cond`, so the other steps pay nothing), amortising generation. Each pool
entry is an independent draw from the generator, so every episode starts from MiniGrid's distribution;
two episodes may share a layout while it sits in the pool. `for_batch` refreshes layouts as fast as
episodes can end. `mode="fresh"` generates a new layout for every env every step and keeps the done
ones (exactly i.i.d., slower; `experiments/bench_maze.py` measures both).
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from envs.maze.env import Env
from envs.maze.state import State, Timestep

MODES = ("pool", "fresh")


@struct.dataclass
class AutoResetState:
    env_state: State  # batched [B]
    pool: State  # batched [P] (size 1 and unused in "fresh" mode)
    cursor: jax.Array  # next pool entry to refresh
    t: jax.Array  # steps taken, for the refresh period
    key: jax.Array


def _select(done, new, old):
    expand = lambda x: done.reshape(done.shape + (1,) * (x.ndim - 1))
    return jax.tree.map(lambda n, o: jnp.where(expand(n), n, o), new, old)


@dataclass(frozen=True)
class AutoReset:
    env: Env
    mode: str = "pool"
    pool_size: int = 4096  # a multiple of `refresh`
    refresh: int = 16
    period: int = 1

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"AutoReset.mode must be one of {MODES}, got {self.mode!r}")
        if (self.pool_size < 1 or not 1 <= self.refresh <= self.pool_size or self.pool_size % self.refresh
                or self.period < 1):
            raise ValueError(
                "AutoReset needs pool_size >= 1, 1 <= refresh <= pool_size, pool_size a multiple of refresh "
                f"and period >= 1, got pool_size={self.pool_size}, refresh={self.refresh}, period={self.period}"
            )

    @classmethod
    def for_batch(cls, env: Env, batch_size: int, mode: str = "pool", period: int = 8) -> "AutoReset":
        """Pool settings for a batch: every `period` steps (at least `max_steps / batch`), refresh as
        many layouts as episodes can end meanwhile (`batch * period / max_steps`, rounded up)."""
        period = max(period, -(-env.max_steps // batch_size))
        refresh = max(1, -(-batch_size * period // env.max_steps))
        return cls(env, mode, pool_size=refresh * max(4, -(-1024 // refresh)), refresh=refresh, period=period)

    def reset(self, key: jax.Array, batch_size: int) -> AutoResetState:
        k_env, k_pool, key = jax.random.split(key, 3)
        pool_n = self.pool_size if self.mode == "pool" else 1
        return AutoResetState(
            self.env.reset_batch(k_env, batch_size), self.env.reset_batch(k_pool, pool_n), jnp.int32(0),
            jnp.int32(0), key,
        )

    def _refresh(self, pool, cursor, key, now):
        """Every `period` steps, overwrite the `refresh` contiguous slots at `cursor` with new layouts.
        Only the chunk passes through the `lax.cond`, and a dynamic-update-slice (not a scatter, not a
        cond over the whole pool) lets XLA update the pool in place instead of copying it every step."""
        old = jax.tree.map(lambda p: jax.lax.dynamic_slice_in_dim(p, cursor, self.refresh, 0), pool)
        chunk = jax.lax.cond(now, lambda: self.env.reset_batch(key, self.refresh), lambda: old)
        pool = jax.tree.map(lambda p, n: jax.lax.dynamic_update_slice_in_dim(p, n, cursor, 0), pool, chunk)
        return pool, jnp.where(now, (cursor + self.refresh) % self.pool_size, cursor)

    def step(self, s: AutoResetState, actions: jax.Array) -> tuple[AutoResetState, Timestep]:
        """Step every env; done ones restart. The Timestep carries the step's reward and flags and the
        post-reset state (gymnasium's same-step autoreset convention)."""
        ts = jax.vmap(self.env.step)(s.env_state, actions)
        batch = actions.shape[0]
        key, k_pick, k_gen = jax.random.split(s.key, 3)
        pool, cursor = s.pool, s.cursor
        if self.mode == "pool":
            # refresh first, then read: the pool is written in place before the gather reads it
            pool, cursor = self._refresh(pool, cursor, k_gen, s.t % self.period == self.period - 1)
            idx = jax.random.randint(k_pick, (batch,), 0, self.pool_size)
            env_state = _select(ts.done, jax.tree.map(lambda p: p[idx], pool), ts.state)
        else:
            env_state = _select(ts.done, self.env.reset_batch(k_gen, batch), ts.state)
        return AutoResetState(env_state, pool, cursor, s.t + 1, key), ts.replace(state=env_state)
