"""Batched auto-reset for rollouts: finished episodes restart from a pool of pre-generated layouts.

Generating a MultiRoom or KeyCorridor layout runs rejection loops; under `vmap` every step would pay
the slowest layout of the batch. `AutoReset(mode="pool")` instead draws a finished env's next layout
from a pool of `pool_size` layouts and, every `period` steps, regenerates `refresh` pool entries inside
the same compiled step (a `lax.cond`, so the other steps pay nothing), amortising generation. Each pool
entry is an independent draw from the generator, so every episode starts from MiniGrid's distribution;
two episodes may share a layout while it sits in the pool. `for_batch` refreshes layouts as fast as
episodes can end, with a pool about as large as the batch. `mode="fresh"` generates a new layout for
every env every step and keeps the done ones (exactly i.i.d., slower; `experiments/bench_maze.py`
measures both). `restart` is the same reset rule for any batched transition (e.g. an SMDP skill step),
and every step reports the final state of an episode that ended (`AutoResetTimestep.final_state`).
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from envs.maze.env import Env
from envs.maze.state import State, Timestep

MODES = ("pool", "fresh")
MIN_POOL = 64  # for_batch keeps at least this many layouts, so tiny batches still see varied layouts


@struct.dataclass
class AutoResetState:
    env_state: State  # batched [B]
    pool: State  # batched [P] (size 1 and unused in "fresh" mode)
    cursor: jax.Array  # next pool entry to refresh
    t: jax.Array  # steps taken, for the refresh period
    key: jax.Array


@struct.dataclass
class AutoResetTimestep(Timestep):
    """A batched `Timestep` whose `state` is already reset where an episode ended; `final_state` is the
    state the step reached before that reset (gymnasium's `final_obs`), equal to `state` elsewhere."""

    final_state: State


def _check_done(s: AutoResetState, done) -> None:
    batch = s.env_state.agent_dir.shape[0]
    if done.shape != (batch,):
        raise ValueError(f"AutoReset.restart: done must have shape ({batch},) for this batch, got {done.shape}")


def _select(done, new, old):
    expand = lambda x: done.reshape(done.shape + (1,) * (x.ndim - 1))
    return jax.tree.map(lambda n, o: jnp.where(expand(n), n, o), new, old)


@dataclass(frozen=True)
class AutoReset:
    """Batched auto-reset for one maze: `reset(key, batch)`, then `step` (low-level actions) or `restart`
    (after any batched transition). Pure and jittable; see the module docstring for the pool."""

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
    def for_batch(cls, env: Env, batch_size: int, mode: str = "pool", period: int = 8,
                  episode_len: int | None = None) -> "AutoReset":
        """Pool settings for a batch: every `period` calls (at least `episode_len / batch`), refresh as many
        layouts as episodes end meanwhile when each lasts `episode_len` calls (`batch * period /
        episode_len`, rounded up), in a pool of about max(batch_size, MIN_POOL) layouts (and at least four
        refreshes), so `reset` costs about one batch of layouts. `episode_len` defaults to the env's
        `max_steps` (low-level steps, the longest episode); pass fewer for skill-level steps."""
        if int(batch_size) != batch_size or batch_size < 1:
            raise ValueError(f"AutoReset.for_batch: batch_size must be a positive int, got {batch_size!r}")
        episode_len = env.max_steps if episode_len is None else episode_len
        if int(episode_len) != episode_len or episode_len < 1:
            raise ValueError(f"AutoReset.for_batch: episode_len must be a positive int, got {episode_len!r}")
        period = max(period, -(-episode_len // batch_size))
        refresh = max(1, -(-batch_size * period // episode_len))
        pool = refresh * max(4, -(-max(batch_size, MIN_POOL) // refresh))
        return cls(env, mode, pool_size=pool, refresh=refresh, period=period)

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

    def restart(self, s: AutoResetState, env_state: State, done: jax.Array) -> AutoResetState:
        """`env_state` (batched) with every env where `done` restarted from a new layout."""
        if self.mode == "pool":
            return self.restart_indexed(s, env_state, done)[0]
        _check_done(s, done)
        key, _, k_gen = jax.random.split(s.key, 3)
        env_state = _select(done, self.env.reset_batch(k_gen, done.shape[0]), env_state)
        return AutoResetState(env_state, s.pool, s.cursor, s.t + 1, key)

    def restart_indexed(self, s: AutoResetState, env_state: State, done: jax.Array):
        """`restart` in pool mode, also saying where each restart came from, so a caller can keep its own
        per-layout data (e.g. an embedding of every pool entry) in step with the pool: (state, idx [B]: the
        pool entry each env would restart from, slot: the first of the `refresh` entries regenerated before
        the draw, refreshed: whether they were)."""
        if self.mode != "pool":
            raise ValueError(f"AutoReset.restart_indexed needs mode='pool', got {self.mode!r}")
        _check_done(s, done)
        batch = s.env_state.agent_dir.shape[0]
        key, k_pick, k_gen = jax.random.split(s.key, 3)
        # refresh first, then read: the pool is written in place before the gather reads it
        now = s.t % self.period == self.period - 1
        pool, cursor = self._refresh(s.pool, s.cursor, k_gen, now)
        idx = jax.random.randint(k_pick, (batch,), 0, self.pool_size)
        env_state = _select(done, jax.tree.map(lambda p: p[idx], pool), env_state)
        return AutoResetState(env_state, pool, cursor, s.t + 1, key), idx, s.cursor, now

    def step(self, s: AutoResetState, actions: jax.Array) -> tuple[AutoResetState, AutoResetTimestep]:
        """Step every env; done ones restart. The Timestep carries the step's reward and flags, the
        post-reset state (gymnasium's same-step autoreset convention) and the pre-reset `final_state`."""
        batch = s.env_state.agent_dir.shape[0]
        if jnp.shape(actions) != (batch,):
            raise ValueError(f"AutoReset.step: actions must have shape ({batch},), one per env, "
                             f"got {jnp.shape(actions)}")
        ts = jax.vmap(self.env.step)(s.env_state, actions)
        s = self.restart(s, ts.state, ts.done)
        return s, AutoResetTimestep(state=s.env_state, reward=ts.reward, terminated=ts.terminated,
                                    truncated=ts.truncated, final_state=ts.state)
