"""Batched auto-reset for rollouts: finished episodes restart from a pool of pre-generated layouts.

Generating a MultiRoom or KeyCorridor layout runs rejection loops; under `vmap` every step would pay
the slowest layout of the batch. `AutoReset(mode="pool")` instead draws a finished env's next layout
from a pool of `pool_size` layouts and regenerates `refresh` pool entries per step inside the same
compiled step, so generation is amortised. Each pool entry is an independent draw from the generator,
so every episode starts from MiniGrid's distribution; two episodes may share a layout while it sits in
the pool. `mode="fresh"` generates a new layout for every env every step and keeps the done ones
(exactly i.i.d., slower; `experiments/bench_maze.py` measures both).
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
    key: jax.Array


def _select(done, new, old):
    return jax.tree.map(lambda n, o: jnp.where(done.reshape(done.shape + (1,) * (n.ndim - 1)), n, o), new, old)


@dataclass(frozen=True)
class AutoReset:
    env: Env
    mode: str = "pool"
    pool_size: int = 4096
    refresh: int = 16

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"AutoReset.mode must be one of {MODES}, got {self.mode!r}")
        if self.pool_size < 1 or self.refresh < 1 or self.refresh > self.pool_size:
            raise ValueError(
                f"AutoReset needs pool_size >= 1 and 1 <= refresh <= pool_size, got {self.pool_size}, {self.refresh}"
            )

    @classmethod
    def for_batch(cls, env: Env, batch_size: int, mode: str = "pool") -> "AutoReset":
        """Pool settings for a batch: refresh as many layouts per step as episodes can end
        (`batch / max_steps`, rounded up), from a pool of at least 1024."""
        refresh = max(1, -(-batch_size // env.max_steps))
        return cls(env, mode, pool_size=max(1024, 4 * refresh), refresh=refresh)

    def _gen(self, key, n):
        return jax.vmap(self.env.reset)(jax.random.split(key, n))

    def reset(self, key: jax.Array, batch_size: int) -> AutoResetState:
        k_env, k_pool, key = jax.random.split(key, 3)
        pool_n = self.pool_size if self.mode == "pool" else 1
        return AutoResetState(self._gen(k_env, batch_size), self._gen(k_pool, pool_n), jnp.int32(0), key)

    def step(self, s: AutoResetState, actions: jax.Array) -> tuple[AutoResetState, Timestep]:
        """Step every env; done ones restart. The Timestep carries the step's reward and flags and the
        post-reset state (gymnasium's autoreset convention)."""
        ts = jax.vmap(self.env.step)(s.env_state, actions)
        batch = actions.shape[0]
        key, k_pick, k_gen = jax.random.split(s.key, 3)
        pool, cursor = s.pool, s.cursor
        if self.mode == "pool":
            idx = jax.random.randint(k_pick, (batch,), 0, self.pool_size)
            fresh = jax.tree.map(lambda p: p[idx], pool)
            slots = (cursor + jnp.arange(self.refresh)) % self.pool_size
            new = self._gen(k_gen, self.refresh)
            pool = jax.tree.map(lambda p, n: p.at[slots].set(n), pool, new)
            cursor = (cursor + self.refresh) % self.pool_size
        else:
            fresh = self._gen(k_gen, batch)
        env_state = _select(ts.done, fresh, ts.state)
        return AutoResetState(env_state, pool, cursor, key), ts.replace(state=env_state)
