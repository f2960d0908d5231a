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
    pool_size: int = 4096
    refresh: int = 16
    period: int = 1

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"AutoReset.mode must be one of {MODES}, got {self.mode!r}")
        if self.pool_size < 1 or not 1 <= self.refresh <= self.pool_size or self.period < 1:
            raise ValueError(
                "AutoReset needs pool_size >= 1, 1 <= refresh <= pool_size and period >= 1, got "
                f"pool_size={self.pool_size}, refresh={self.refresh}, period={self.period}"
            )

    @classmethod
    def for_batch(cls, env: Env, batch_size: int, mode: str = "pool", period: int = 8) -> "AutoReset":
        """Pool settings for a batch: every `period` steps (at least `max_steps / batch`), refresh as
        many layouts as episodes can end meanwhile (`batch * period / max_steps`, rounded up)."""
        period = max(period, -(-env.max_steps // batch_size))
        refresh = max(1, -(-batch_size * period // env.max_steps))
        return cls(env, mode, pool_size=max(1024, 4 * refresh), refresh=refresh, period=period)

    def reset(self, key: jax.Array, batch_size: int) -> AutoResetState:
        k_env, k_pool, key = jax.random.split(key, 3)
        pool_n = self.pool_size if self.mode == "pool" else 1
        return AutoResetState(
            self.env.reset_batch(k_env, batch_size), self.env.reset_batch(k_pool, pool_n), jnp.int32(0),
            jnp.int32(0), key,
        )

    def _refresh(self, pool, cursor, key):
        slots = (cursor + jnp.arange(self.refresh)) % self.pool_size
        new = self.env.reset_batch(key, self.refresh)
        return jax.tree.map(lambda p, n: p.at[slots].set(n), pool, new), (cursor + self.refresh) % self.pool_size

    def step(self, s: AutoResetState, actions: jax.Array) -> tuple[AutoResetState, Timestep]:
        """Step every env; done ones restart. The Timestep carries the step's reward and flags and the
        post-reset state (gymnasium's same-step autoreset convention)."""
        ts = jax.vmap(self.env.step)(s.env_state, actions)
        batch = actions.shape[0]
        key, k_pick, k_gen = jax.random.split(s.key, 3)
        pool, cursor = s.pool, s.cursor
        if self.mode == "pool":
            idx = jax.random.randint(k_pick, (batch,), 0, self.pool_size)
            fresh = jax.tree.map(lambda p: p[idx], pool)
            pool, cursor = jax.lax.cond(
                s.t % self.period == self.period - 1,
                lambda: self._refresh(pool, cursor, k_gen),
                lambda: (pool, cursor),
            )
        else:
            fresh = self.env.reset_batch(k_gen, batch)
        env_state = _select(ts.done, fresh, ts.state)
        return AutoResetState(env_state, pool, cursor, s.t + 1, key), ts.replace(state=env_state)
