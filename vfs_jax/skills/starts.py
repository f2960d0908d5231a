"""Start states for training and evaluating skills: a jitted, batched generator over many maze tasks.

The high level calls a skill from any state it meets, so skills learn from the states an exploring
high-level policy visits: walkers on every task follow the scripted policy over the oracle VFS,
replaced by a uniformly random skill with probability `eps` (opened doors, carried keys, keys dropped
elsewhere and visited rooms then all appear), executed by the oracle skills, restarting finished
episodes (`AutoReset`). Every step writes the walkers' states, padded with walls to one `size`, into a
ring pool that `sample` draws from. Padding keeps all tasks in one batch; every skill and network here
is convolutional or pose-local, so the padding changes nothing they compute.
"""

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

import envs.maze as M
from envs.maze import core
from envs.maze.autoreset import AutoReset, AutoResetState
from envs.maze.state import State
from vfs_jax.nets import pad_grid
from vfs_jax.skills.executor import execute
from vfs_jax.skills.library import Skill, default_library
from vfs_jax.skills.oracle import OraclePolicy, exact_values
from vfs_jax.skills.scripted import scripted_choice

# the six tasks of Table 1 and the goal-square KeyCorridor variants
TASKS = M.PAPER_TASKS + ("KeyCorridorGoal-S3R3", "KeyCorridorGoal-S6R3")


@struct.dataclass
class Starts:
    walkers: tuple  # one AutoResetState per task
    pool: State  # padded states [P]
    pool_task: jax.Array  # int32[P], index into `tasks`
    cursor: jax.Array
    key: jax.Array


def pad_state(s: State, size: int) -> State:
    return s.replace(grid=pad_grid(s.grid, size))


@dataclass(frozen=True)
class StartSampler:
    """`init(key) -> Starts` (fills the pool), `refresh(st)` (one skill step of every walker, written to
    the pool), `sample(st, key, n) -> (State[n], task[n])`; all pure and jittable."""

    tasks: tuple[str, ...] = TASKS
    walkers: int = 32  # per task
    pool_size: int = 4096
    eps: float = 0.5
    size: int = 25
    library: tuple[Skill, ...] = default_library()

    def __post_init__(self):
        for t in self.tasks:
            M.make(t)  # ValueError naming the valid tasks
        if not self.tasks:
            raise ValueError("StartSampler.tasks must name at least one maze task")
        if self.walkers < 1 or self.pool_size < 1:
            raise ValueError(f"StartSampler needs walkers >= 1 and pool_size >= 1, got {self.walkers}, "
                             f"{self.pool_size}")
        if self.pool_size % (self.walkers * len(self.tasks)):
            raise ValueError(f"StartSampler.pool_size ({self.pool_size}) must be a multiple of walkers x tasks "
                             f"({self.walkers * len(self.tasks)})")
        if not 0.0 <= self.eps <= 1.0:
            raise ValueError(f"StartSampler.eps must be in [0, 1], got {self.eps}")
        big = max(max(M.make(t).width, M.make(t).height) for t in self.tasks)
        if self.size < big:
            raise ValueError(f"StartSampler.size must be >= {big} (the largest grid of {self.tasks}), got {self.size}")

    def _resets(self):
        return [AutoReset.for_batch(M.make(t), self.walkers, episode_len=max(1, M.make(t).max_steps // 8))
                for t in self.tasks]

    def _walk(self, ar: AutoReset, s: AutoResetState, key) -> AutoResetState:
        k_mix, k_rand = jax.random.split(key)
        states = s.env_state
        z = jax.vmap(lambda st: exact_values(st, self.library))(states)
        scripted = jax.vmap(lambda v: scripted_choice(v, self.library))(z)
        rand = jax.random.randint(k_rand, (self.walkers,), 0, len(self.library))
        skill = jnp.where(jax.random.uniform(k_mix, (self.walkers,)) < self.eps, rand, scripted)
        pol = OraclePolicy(self.library)
        res = jax.vmap(lambda st, o: execute(ar.env, st, o, pol, self.library))(states, skill)
        return ar.restart(s, res.state, res.done)

    def _write(self, st: Starts, walkers) -> Starts:
        n = self.walkers * len(self.tasks)
        padded = [pad_state(w.env_state, self.size) for w in walkers]
        batch = jax.tree.map(lambda *xs: jnp.concatenate(xs), *padded)
        task = jnp.repeat(jnp.arange(len(self.tasks), dtype=jnp.int32), self.walkers)
        pool = jax.tree.map(lambda p, b: jax.lax.dynamic_update_slice_in_dim(p, b, st.cursor, 0), st.pool, batch)
        pool_task = jax.lax.dynamic_update_slice_in_dim(st.pool_task, task, st.cursor, 0)
        return st.replace(walkers=tuple(walkers), pool=pool, pool_task=pool_task,
                          cursor=(st.cursor + n) % self.pool_size)

    def step(self, st: Starts) -> Starts:
        """One skill execution for every walker; their new states overwrite the oldest pool entries."""
        key, *ks = jax.random.split(st.key, len(self.tasks) + 1)
        walkers = [self._walk(ar, w, k) for ar, w, k in zip(self._resets(), st.walkers, ks, strict=True)]
        return self._write(st.replace(key=key), walkers)

    def init(self, key) -> Starts:
        """Fresh walkers on every task; the pool holds their first states, repeated (`fill` refreshes it)."""
        key, *ks = jax.random.split(key, len(self.tasks) + 1)
        walkers = tuple(ar.reset(k, self.walkers) for ar, k in zip(self._resets(), ks, strict=True))
        one = jax.tree.map(lambda x: x[0], pad_state(walkers[0].env_state, self.size))
        pool = jax.tree.map(lambda x: jnp.zeros((self.pool_size,) + x.shape, x.dtype), one)
        st = Starts(walkers, pool, jnp.zeros(self.pool_size, jnp.int32), jnp.int32(0), key)
        for _ in range(self.pool_size // (self.walkers * len(self.tasks))):
            st = self._write(st, walkers)
        return st

    @property
    def fill_steps(self) -> int:
        """Walker steps that replace the whole pool."""
        return self.pool_size // (self.walkers * len(self.tasks))

    def sample(self, st: Starts, key, n: int):
        idx = jax.random.randint(key, (n,), 0, self.pool_size)
        return jax.tree.map(lambda p: p[idx], st.pool), st.pool_task[idx]


@functools.lru_cache(maxsize=None)
def compiled(sampler: StartSampler):
    """The jitted (init, step) of a sampler, one pair per distinct sampler in a process (learners and
    held-out sets with the same sizes share them)."""
    return jax.jit(sampler.init), jax.jit(sampler.step)


def filled(sampler: StartSampler, key, step=None) -> Starts:
    """A pool of states all visited by the walkers (not the initial placeholder): `init`, then
    `fill_steps` jitted walker steps from the host (pass a jitted `sampler.step` to reuse a compile).
    Held-out sets are `filled(dataclasses.replace(sampler, pool_size=n), held_out_key).pool`."""
    init, own_step = compiled(sampler)
    step = step or own_step
    st = init(key)
    for _ in range(sampler.fill_steps):
        st = step(st)
    return st


class Dynamics:
    """MiniGrid's step for any (padded) grid: what `execute` needs of an env to run skills on pool states."""

    step = staticmethod(core.step)


DYNAMICS = Dynamics()
