"""The SMDP executor: run one skill for up to tau low-level steps inside the compiled loop.

A skill runs until its success predicate holds, tau steps pass, or the episode ends (terminated or
truncated at the env's `max_steps`, counted in low-level steps exactly as in MiniGrid). Whether it
may start depends on who provides it (`Policy.gated`):
- a given (oracle) skill starts only where the oracle's initiation holds (a BFS reachability check);
- a learned skill uses no initiation set (paper §3): it starts whenever it has not already succeeded.
Every skill whose object type appears nowhere in the observation (neither in the grid nor carried)
is a no-op, as is an out-of-range skill id inside `jit` (a concrete one raises ValueError). A skill
that does not start leaves the world unchanged and costs one low-level step (a `done` action), so a
high-level policy can never stall without spending budget.
"""

from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.maze import constants as C
from envs.maze.state import State
from vfs_jax.skills import oracle
from vfs_jax.skills.library import Skill
from vfs_jax.skills.oracle import OraclePolicy  # noqa: F401  (re-exported: the executor's default policy)

MODES = ("while", "scan")


class Policy(Protocol):
    """Low-level policies for every skill: `begin` once per execution, then `act` each step.
    `gated[i]` says whether skill i is a given skill that keeps the oracle's initiation gate."""

    gated: tuple[bool, ...]

    def begin(self, state: State, skill: jax.Array) -> Any: ...

    def act(self, ctx: Any, state: State, skill: jax.Array) -> jax.Array: ...


@struct.dataclass
class SkillResult:
    """One skill execution. `terminated` / `truncated` are the env's flags after the last low-level step
    (MiniGrid's: the goal or target reached / `max_steps` used up; both may hold), so a learner can
    bootstrap through truncation and never through termination."""

    state: State
    steps: jax.Array  # low-level steps used (>= 1)
    success: jax.Array  # the skill's predicate holds at the end (False for an invalid id)
    reward: jax.Array  # env reward summed over the low-level steps
    terminated: jax.Array
    truncated: jax.Array
    ran: jax.Array  # the skill started (False: a one-step no-op)

    @property
    def done(self) -> jax.Array:
        """The episode ended."""
        return self.terminated | self.truncated


def present(state: State, obj) -> jax.Array:
    """Whether an object of type `obj` is in the grid or carried (a skill about an absent type is a no-op)."""
    return jnp.any(state.grid[..., 0] == obj) | (state.carrying[0] == obj)


def initiation(state: State, library: tuple[Skill, ...], skill) -> jax.Array:
    """Whether the oracle says the skill can run now (and has not already succeeded)."""
    return oracle.skill_steps(state, library, skill)[1]


def _check_id(skill, k: int):
    try:
        s = np.asarray(skill)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return  # traced inside jit: an out-of-range id is a no-op there
    if s.ndim == 0 and not 0 <= int(s) < k:
        raise ValueError(f"execute: skill id must be in [0, {k}) for a library of {k} skills, got {int(s)}")


def _start(state: State, skill, policy: Policy, library: tuple[Skill, ...], allowed=True):
    """What an execution needs before its first step: the clipped id, its kind / object / tau, whether it
    already succeeded, and whether it runs (`execute`'s rules; shared by `execute` and `execute_batch`)."""
    k = len(library)
    gated = np.asarray(policy.gated, bool)
    if gated.shape != (k,):
        raise ValueError(f"execute: policy.gated must have one entry per skill ({k}), got {gated.shape}")
    _check_id(skill, k)
    skill = jnp.asarray(skill, jnp.int32)
    valid = (skill >= 0) & (skill < k)
    sid = jnp.clip(skill, 0, k - 1)
    p = oracle.library_arrays(library)
    kind, obj, tau = (oracle.param(p, f, sid) for f in ("kind", "obj", "tau"))
    already = oracle.success(state, kind, obj)
    learned_may = ~already
    if gated.any():  # the oracle is traced only when some skill is a given one
        oracle_may = initiation(state, library, sid)
        may = jnp.where(jnp.asarray(gated)[sid], oracle_may, learned_may) if not gated.all() else oracle_may
    else:
        may = learned_may
    runs = valid & present(state, obj) & may & jnp.asarray(allowed, bool)
    return {"valid": valid, "sid": sid, "kind": kind, "obj": obj, "tau": tau, "already": already, "runs": runs}


def execute(env, state: State, skill, policy: Policy, library: tuple[Skill, ...], mode: str = "while",
            trace: bool = False, allowed=True):
    """Run skill id `skill` from `state` with `policy`. `mode`: "while" (a `while_loop`) or "scan" (a
    masked `scan` of tau steps); both give identical results, `bench_skills` measures which is faster.
    `allowed` (bool, may be traced) is the caller's own initiation on top of the policy's: False makes the
    skill a one-step no-op (e.g. a learned skill its learned critic reads as not runnable).
    `trace=True` (scan mode) also returns the per-step record [tau]: `alive` (the step was taken),
    `pos`, `dir` before it, `action`, `pos2`, `dir2` and `success` after it."""
    if mode not in MODES:
        raise ValueError(f"execute: mode must be one of {MODES}, got {mode!r}")
    if trace and mode != "scan":
        raise ValueError("execute: trace=True needs mode='scan' (a while_loop keeps no per-step record)")
    st = _start(state, skill, policy, library, allowed)
    # a concrete id reaches the policy as a Python int, so a mixed policy traces only that skill's branch
    psid = int(skill) if isinstance(skill, (int, np.integer)) else st["sid"]
    return _walk(env, state, st, policy.begin(state, psid), policy, psid, library, mode, trace)


def execute_batch(env, states: State, skills, policy: Policy, library: tuple[Skill, ...], allowed=None,
                  mode: str = "while") -> SkillResult:
    """`execute` of one skill per state of a batch (`states` [n, ...], `skills` int[n], `allowed` bool[n] or
    None), equal to vmapping `execute`. A policy with `begin_batch(states, skills, runs)` prepares the whole
    batch at once, so it can skip the work of executions that do not need it (a learned policy computes its
    GoTo maps only for the states that run a learned skill; `LearnedPolicy.compact`)."""
    if mode not in MODES:
        raise ValueError(f"execute_batch: mode must be one of {MODES}, got {mode!r}")
    skills = jnp.asarray(skills, jnp.int32)
    allowed = jnp.ones(skills.shape, bool) if allowed is None else jnp.asarray(allowed, bool)
    if not hasattr(policy, "begin_batch"):
        return jax.vmap(lambda s, o, ok: execute(env, s, o, policy, library, mode, allowed=ok))(states, skills, allowed)
    st = jax.vmap(lambda s, o, ok: _start(s, o, policy, library, ok))(states, skills, allowed)
    ctx = policy.begin_batch(states, st["sid"], st["runs"])
    return jax.vmap(lambda s, t, c: _walk(env, s, t, c, policy, t["sid"], library, mode, False))(states, st, ctx)


def _walk(env, state: State, st: dict, ctx, policy: Policy, psid, library, mode: str, trace: bool):
    """Step the skill prepared by `_start` (with the policy's context `ctx`) until it ends."""
    kind, obj, tau, runs = st["kind"], st["obj"], st["tau"], st["runs"]
    zero = jnp.zeros((), jnp.int32)

    def step(c):
        s, t, _, rew, _, _ = c
        a = jnp.where(runs, policy.act(ctx, s, psid), C.DONE)
        ts = env.step(s, a)
        succ = oracle.success(ts.state, kind, obj)
        return (ts.state, t + 1, succ, rew + ts.reward, ts.terminated, ts.truncated), a

    body = lambda c: step(c)[0]

    def more(c):
        _, t, succ, _, term, trunc = c
        return (t == 0) | (runs & (t < tau) & ~succ & ~term & ~trunc)

    init = (state, zero, st["already"], jnp.float32(0), jnp.bool_(False), jnp.bool_(False))
    if mode == "while":
        out = jax.lax.while_loop(more, body, init)
    else:
        def scan_body(c, _):
            alive = more(c)
            new, a = step(c)
            rec = {"alive": alive, "pos": c[0].agent_pos, "dir": c[0].agent_dir, "action": a,
                   "pos2": new[0].agent_pos, "dir2": new[0].agent_dir, "success": new[2]} if trace else None
            return jax.tree.map(lambda n, o: jnp.where(alive, n, o), new, c), rec

        tau_max = int(oracle.library_arrays(library)["tau"].max())
        out, rec = jax.lax.scan(scan_body, init, None, length=tau_max)
    s, t, succ, rew, term, trunc = out
    res = SkillResult(state=s, steps=t, success=succ & st["valid"], reward=rew, terminated=term, truncated=trunc,
                      ran=runs)
    return (res, rec) if trace else res
