"""Observation transitions for the offline baselines (AE, CPC): observations from all maze tasks,
collected by executing the skills open loop (App. A.1).

The walkers of a `StartSampler` (every task; the scripted policy over the oracle values mixed with
random skills, oracle skill executions, auto-resets) take skill steps until enough pairs are kept;
each step gives one (observation, next observation) pair per walker, padded to the sampler's size.
This is data collection before training, so a jitted step per host call is enough (the learners'
loops are compiled whole).
A pair that crosses an episode restart (the step count went down) or whose skill changed nothing (a
no-op: not runnable, or an ungated skill that failed) is dropped, so every `next` follows its `obs` by
one skill execution that did something.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from vfs_jax.skills.starts import StartSampler, pad_state
from vfs_jax.vfs import skill_obs


def _states(sampler: StartSampler, st):
    padded = [pad_state(w.env_state, sampler.size) for w in st.walkers]
    return jax.tree.map(lambda *xs: jnp.concatenate(xs), *padded)


@functools.partial(jax.jit, static_argnums=0)
def _step(sampler: StartSampler, st):
    """One skill step of every walker: (state, obs, next, kept)."""
    before = _states(sampler, st)
    st = sampler.step(st)
    after = _states(sampler, st)
    o1, o2 = skill_obs(before), skill_obs(after)
    changed = (o1.image != o2.image).any(axis=(1, 2, 3)) | (o1.carrying != o2.carrying).any(axis=1)
    return st, o1, o2, changed & (after.step_count > before.step_count)


def collect(sampler: StartSampler, key, n: int, max_steps: int | None = None) -> dict:
    """{"obs", "next"}: `SkillObs` [n] (host numpy, uint8), the first n transitions kept; the walkers step
    (one jitted call per skill step, compiled once per sampler) until n are kept or `max_steps` (default
    20 n / walkers) is reached, which raises. A ValueError when n < 1."""
    if n < 1:
        raise ValueError(f"collect: n must be >= 1, got {n}")
    per_step = sampler.walkers * len(sampler.tasks)
    max_steps = max_steps or 20 * -(-n // per_step)
    st = _init(sampler, key)
    parts, kept = [], 0
    for _ in range(max_steps):
        st, o1, o2, ok = _step(sampler, st)
        ok = np.asarray(ok)
        o1, o2 = jax.device_get((o1, o2))
        parts.append((jax.tree.map(lambda x: x[ok], o1), jax.tree.map(lambda x: x[ok], o2)))
        kept += int(ok.sum())
        if kept >= n:
            break
    else:
        raise RuntimeError(f"collect: only {kept} of {n} transitions kept after {max_steps} skill steps")
    cat = lambda i: jax.tree.map(lambda *xs: np.concatenate(xs)[:n], *[p[i] for p in parts])
    return {"obs": cat(0), "next": cat(1)}


@functools.partial(jax.jit, static_argnums=0)
def _init(sampler: StartSampler, key):
    return sampler.init(key)
