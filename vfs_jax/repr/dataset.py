"""Observation transitions for the offline baselines (AE, CPC): observations from all maze tasks,
collected by executing the skills open loop (App. A.1).

The walkers of a `StartSampler` (every task; the scripted policy over the oracle values mixed with
random skills, oracle skill executions, auto-resets) take `steps` skill steps in one `lax.scan`;
each step gives one (observation, next observation) pair per walker, padded to the sampler's size.
A pair that crosses an episode restart (the step count went down) or whose skill changed nothing (a
no-op: not runnable, or an ungated skill that failed) is dropped, so every `next` follows its `obs` by
one skill execution that did something.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from vfs_jax.skills.starts import StartSampler, pad_state
from vfs_jax.vfs import SkillObs, skill_obs


def _states(sampler: StartSampler, st):
    padded = [pad_state(w.env_state, sampler.size) for w in st.walkers]
    return jax.tree.map(lambda *xs: jnp.concatenate(xs), *padded)


@functools.partial(jax.jit, static_argnums=(0, 2))
def _rollout(sampler: StartSampler, key, steps: int):
    st = sampler.init(key)

    def body(st, _):
        before = _states(sampler, st)
        st = sampler.step(st)
        after = _states(sampler, st)
        o1, o2 = skill_obs(before), skill_obs(after)
        changed = (o1.image != o2.image).any(axis=(1, 2, 3)) | (o1.carrying != o2.carrying).any(axis=1)
        return st, (o1, o2, changed & (after.step_count > before.step_count))

    _, (obs, nxt, ok) = jax.lax.scan(body, st, None, length=steps)
    return obs, nxt, ok


def collect(sampler: StartSampler, key, n: int) -> dict:
    """{"obs", "next"}: `SkillObs` [m] (host numpy, uint8), the first m <= n transitions kept of enough
    rollout steps for 1.25 n pairs (about a fifth are dropped); a ValueError when n < 1."""
    if n < 1:
        raise ValueError(f"collect: n must be >= 1, got {n}")
    per_step = sampler.walkers * len(sampler.tasks)
    steps = -(-(5 * n) // (4 * per_step))
    obs, nxt, ok = jax.device_get(_rollout(sampler, key, steps))
    keep = np.flatnonzero(np.asarray(ok).reshape(-1))[:n]
    flat = lambda o: SkillObs(image=np.asarray(o.image).reshape((-1,) + o.image.shape[2:])[keep],
                              carrying=np.asarray(o.carrying).reshape((-1, 2))[keep])
    return {"obs": flat(obs), "next": flat(nxt)}
