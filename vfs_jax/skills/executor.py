"""The SMDP executor: run one skill for up to tau low-level steps inside the compiled loop.

A skill runs until its success predicate holds, tau steps pass, or the episode ends (terminated or
truncated at the env's `max_steps`, counted in low-level steps exactly as in MiniGrid). A skill that
cannot run (initiation false) or has already succeeded leaves the world unchanged and costs one
low-level step (a `done` action), so a high-level policy can never stall without spending budget.
"""

from dataclasses import dataclass
from typing import Any, Protocol

import jax
import jax.numpy as jnp
from flax import struct

from envs.maze import constants as C
from envs.maze.state import State
from vfs_jax.skills import oracle
from vfs_jax.skills.library import Skill


class Policy(Protocol):
    """Low-level policies for every skill: `begin` once per execution, then `act` each step."""

    def begin(self, state: State, skill: jax.Array) -> Any: ...

    def act(self, ctx: Any, state: State, skill: jax.Array) -> jax.Array: ...


@dataclass(frozen=True)
class OraclePolicy:
    """BFS-optimal policies. The distance map is computed once per execution: while a skill walks,
    nothing in the grid moves, so the map stays exact."""

    library: tuple[Skill, ...]

    def begin(self, state, skill):
        p = oracle.library_arrays(self.library)
        kind, obj = oracle.param(p, "kind", skill), oracle.param(p, "obj", skill)
        return oracle.distance_map(state, kind, obj, int(p["tau"].max()))

    def act(self, ctx, state, skill):
        final = oracle.param(oracle.library_arrays(self.library), "final", skill)
        return oracle.oracle_action(state, ctx, final)


@struct.dataclass
class SkillResult:
    state: State
    steps: jax.Array  # low-level steps used (>= 1)
    success: jax.Array  # the skill's predicate holds at the end
    reward: jax.Array  # env reward summed over the low-level steps
    done: jax.Array  # the episode ended (terminated or truncated)
    terminated: jax.Array


def initiation(state: State, library: tuple[Skill, ...], skill) -> jax.Array:
    """Whether the skill can run now (and has not already succeeded)."""
    _, can_run, _ = oracle.skill_steps(state, oracle.library_arrays(library), skill)
    return can_run


def execute(env, state: State, skill, policy: Policy, library: tuple[Skill, ...], mode: str = "while") -> SkillResult:
    """Run skill id `skill` from `state`. `mode`: "while" (a `while_loop`) or "scan" (a masked
    `scan` of tau steps); both give identical results, `bench_skills` measures which is faster."""
    if mode not in ("while", "scan"):
        raise ValueError(f"execute: mode must be 'while' or 'scan', got {mode!r}")
    p = oracle.library_arrays(library)
    kind, obj, tau = (oracle.param(p, k, skill) for k in ("kind", "obj", "tau"))
    runs = initiation(state, library, skill)
    ctx = policy.begin(state, skill)
    zero = jnp.zeros((), jnp.int32)

    def body(c):
        s, t, _, rew, done, term = c
        a = jnp.where(runs, policy.act(ctx, s, skill), C.DONE)
        ts = env.step(s, a)
        succ = oracle.success(ts.state, kind, obj)
        return ts.state, t + 1, succ, rew + ts.reward, ts.done, ts.terminated

    def more(c):
        _, t, succ, _, done, _ = c
        return (t == 0) | (runs & (t < tau) & ~succ & ~done)

    init = (state, zero, oracle.success(state, kind, obj), jnp.float32(0), jnp.bool_(False), jnp.bool_(False))
    if mode == "while":
        out = jax.lax.while_loop(more, body, init)
    else:
        def scan_body(c, _):
            return jax.tree.map(lambda n, o: jnp.where(more(c), n, o), body(c), c), None

        out = jax.lax.scan(scan_body, init, None, length=int(p["tau"].max()))[0]
    s, t, succ, rew, done, term = out
    return SkillResult(state=s, steps=t, success=succ, reward=rew, done=done, terminated=term)
