"""Model-predictive control over skills: observe, plan, execute the first skill, re-plan (paper §6).

The episode is batched over episodes and written against four functions, so it knows no environment:
`observe(states) -> (x, valid)` (the representation of each state and which skills may be sampled),
`plan(params, keys, x, goal, valid) -> PlanInfo` (a vmapped `vfs_jax.mb.planners.make_plan`),
`step(states, skills) -> (states, info)` (skill -1 is a no-op), `reached(states) -> bool[n]`.
An episode stops when its goal holds or after `budget` skills; success means the goal holds at the end.
`run` is the host loop (the CPU path: the skills run on C MuJoCo between jitted planning steps);
`make_scan` is the same loop as one `lax.scan` for a jittable step (MJX on an accelerator).
"""

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from vfs_jax import shard


@struct.dataclass
class Episodes:
    success: jax.Array  # bool[n]: the goal holds at the end
    skills_used: jax.Array  # int32[n]: skills executed until the goal held (budget when it never did)
    skills: jax.Array  # int32[budget, n]: the executed skill per step (-1 once done)
    x: jax.Array  # f32[budget + 1, n, ...]: the representation seen before each step, and at the end
    cost: jax.Array  # f32[budget, n]: the planner's best cost per step


def _decide(plan, params, key, x, goal, valid, done):
    info = plan(params, jax.random.split(key, x.shape[0]), x, goal, valid)
    return jnp.where(done, -1, info.skill).astype(jnp.int32), info.cost


def run(plan, params, observe, step, reached, states, goal, key, budget: int, progress=None, on_step=None) -> Episodes:
    """The host MPC loop; `progress(t, done)` is called after each step (a tqdm update, say), and
    `on_step(t, states, info)` with the states after it and the step's info (a diagnostic's hook)."""
    if not isinstance(budget, int) or budget < 1:
        raise ValueError(f"mpc.run: budget must be a positive int, got {budget!r}")
    done = np.asarray(reached(states))
    used = np.zeros(done.shape, np.int32)
    xs, sk, costs = [], [], []
    keys = jax.random.split(key, budget)  # as `make_scan` draws them, so the two loops agree
    for t in range(budget):
        x, valid = observe(states)
        skill, cost = _decide(plan, params, keys[t], x, goal, valid, jnp.asarray(done))
        states, info = step(states, skill)
        if on_step is not None:
            on_step(t, states, info)
        xs.append(np.asarray(x))
        sk.append(np.asarray(skill))
        costs.append(np.asarray(cost))
        used = np.where(done, used, t + 1)
        done = done | np.asarray(reached(states))
        if progress is not None:
            progress(t, done)
    xs.append(np.asarray(observe(states)[0]))
    return Episodes(jnp.asarray(done), jnp.asarray(used), jnp.asarray(np.stack(sk)), jnp.asarray(np.stack(xs)),
                    jnp.asarray(np.stack(costs)))


def make_scan(plan, observe, step, reached, budget: int, mesh=None):
    """episodes(params, states, goal, key) -> (end states, Episodes): `run` as one `lax.scan` (jit it). With a
    `vfs_jax.shard.mesh`, the episodes stay split over its env axis (place `states` and `goal` with
    `shard.put_envs`); episodes share nothing, so nothing crosses devices."""

    def episodes(params, states, goal, key):
        done0 = reached(states)

        def body(carry, k):
            states, done, used = carry
            x, valid = observe(states)
            skill, cost = _decide(plan, params, k, x, goal, valid, done)
            states = shard.constrain(step(states, skill)[0], mesh)
            used = jnp.where(done, used, used + 1)
            return (states, done | reached(states), used), (x, skill, cost)

        (states, done, used), (xs, sk, cost) = jax.lax.scan(body, (states, done0, jnp.zeros(done0.shape, jnp.int32)),
                                                            jax.random.split(key, budget))
        xs = jnp.concatenate([xs, observe(states)[0][None]], 0)
        return states, Episodes(done, used, sk, xs, cost)

    return episodes
