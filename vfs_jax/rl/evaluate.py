"""Evaluation of a high-level policy (paper App. A.1): fixed held-out layouts, no updates, success,
SPL against the BFS optimum and skills per episode, with a 95% Wilson interval for success."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from envs.maze.bfs import optimal_steps
from vfs_jax.rl import explore
from vfs_jax.rl.ddqn import Trainer, eps_greedy


def episodes(tr: Trainer, params, layouts, key, eps, cap=None, allowed=None, after_noop: bool = False):
    """Run one episode from each layout (batched `State`) with epsilon-greedy Q(Z, .): success, low-level
    steps and skills used, each [N]. An episode ends as the env ends it (terminated or max_steps), or after
    `cap` decisions (may be traced; default max_steps, which no episode can exceed: every skill costs at
    least one low-level step). `allowed` (bool[k], may be traced): the skills the policy picks among
    (`vfs_jax.skills.available`: a zero-shot target's own skills); default all. `after_noop` (static): the
    skill after a one-step no-op is random, as in training with `DDQNConfig.explore_noop`."""
    n = layouts.agent_dir.shape[0]
    cap = tr.env.max_steps if cap is None else cap

    def more(c):
        _, done, *_, t, _ = c  # (..., decisions, last skill a no-op)
        return (t < cap) & ~jnp.all(done)

    def body(c):
        states, done, success, steps, skills, key, t, noop = c
        key, k1, k2 = jax.random.split(key, 3)
        q, z = tr.act(params, states)
        e = explore.after_noop(eps, noop) if after_noop else eps
        res = tr.execute_batch(states, eps_greedy(k1, k2, q, e, tr.runnable(z, allowed)), z)
        live = ~done
        states = jax.tree.map(lambda new, old: jnp.where(live.reshape((n,) + (1,) * (new.ndim - 1)), new, old),
                              res.state, states)
        success = success | (live & res.terminated & (res.reward > 0))
        return (states, done | (live & res.done), success, steps + jnp.where(live, res.steps, 0),
                skills + live.astype(jnp.int32), key, t + 1, ~res.ran)

    z0 = jnp.zeros(n, jnp.int32)
    init = (layouts, jnp.zeros(n, bool), jnp.zeros(n, bool), z0, z0, key, jnp.int32(0), jnp.zeros(n, bool))
    _, _, success, steps, skills, _, _, _ = jax.lax.while_loop(more, body, init)
    return {"success": success, "steps": steps, "skills": skills}


def optimal(env, layouts):
    """int32[N]: BFS-optimal low-level steps of each layout (`envs.maze.bfs.optimal_steps`)."""
    return jax.vmap(lambda s: optimal_steps(s, env.plan))(layouts)


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95% Wilson score interval of a success rate."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarize(success, steps, skills, opt) -> dict:
    """Success rate (with its interval), SPL = mean(success * opt / max(steps, opt)), skills per episode."""
    success, steps, skills, opt = (np.asarray(x).reshape(-1) for x in (success, steps, skills, opt))
    n, k = success.size, int(success.sum())
    spl = success * opt / np.maximum(steps, opt)
    lo, hi = wilson(k, n)
    return {"n": n, "success": k / n, "ci95": [lo, hi], "spl": float(spl.mean()),
            "mean_skills": float(skills.mean()), "mean_steps": float(steps.mean())}
