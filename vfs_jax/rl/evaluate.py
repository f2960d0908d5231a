"""Evaluation of a high-level policy (paper App. A.1): fixed held-out layouts, no updates, success,
SPL against the BFS optimum and skills per episode, with a 95% Wilson interval for success."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from envs.maze.bfs import optimal_steps
from vfs_jax.rl import explore
from vfs_jax.rl.ddqn import Trainer, eps_greedy


def episodes(tr: Trainer, params, layouts, key, eps, cap=None, allowed=None, after_noop=False):
    """Run one episode from each layout (batched `State`) with epsilon-greedy Q(Z, .): success, low-level
    steps, skills used and the last skill picked (what a failed episode ended on, e.g. a no-op it repeated),
    each [N]. An episode ends as the env ends it (terminated or max_steps), or after
    `cap` decisions (may be traced; default max_steps, which no episode can exceed: every skill costs at
    least one low-level step). `allowed` (bool[k], may be traced): the skills the policy picks among
    (`vfs_jax.skills.available`: a zero-shot target's own skills); default all. `after_noop` (bool, may be
    traced, so one compiled evaluation serves both rules): the skill after a one-step no-op is random, as in
    training with `DDQNConfig.explore_noop`."""
    n = layouts.agent_dir.shape[0]
    cap = tr.env.max_steps if cap is None else cap

    def more(c):
        _, done, *_, t, _, _ = c  # (..., decisions, last skill a no-op, last skill)
        return (t < cap) & ~jnp.all(done)

    def body(c):
        states, done, success, steps, skills, key, t, noop, last = c
        key, k1, k2 = jax.random.split(key, 3)
        q, z = tr.act(params, states)
        e = jnp.where(after_noop, explore.after_noop(eps, noop), eps)
        a = eps_greedy(k1, k2, q, e, tr.runnable(z, allowed))
        res = tr.execute_batch(states, a, z)
        live = ~done
        states = jax.tree.map(lambda new, old: jnp.where(live.reshape((n,) + (1,) * (new.ndim - 1)), new, old),
                              res.state, states)
        success = success | (live & res.terminated & (res.reward > 0))
        return (states, done | (live & res.done), success, steps + jnp.where(live, res.steps, 0),
                skills + live.astype(jnp.int32), key, t + 1, ~res.ran, jnp.where(live, a, last))

    z0 = jnp.zeros(n, jnp.int32)
    init = (layouts, jnp.zeros(n, bool), jnp.zeros(n, bool), z0, z0, key, jnp.int32(0), jnp.zeros(n, bool), z0 - 1)
    _, _, success, steps, skills, _, _, _, last = jax.lax.while_loop(more, body, init)
    return {"success": success, "steps": steps, "skills": skills, "last_skill": last}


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


def summarize(success, steps, skills, opt, last_skill=None, names=None) -> dict:
    """Success rate (with its interval), SPL = mean(success * opt / max(steps, opt)), skills per episode. With
    [seeds, layouts] arrays, also each seed's success; with `last_skill` and the library's `names`, how many
    failed episodes ended on each skill (a greedy no-op loop shows as one skill)."""
    per_seed = np.asarray(success).mean(axis=-1).reshape(-1).tolist() if np.ndim(success) == 2 else None
    success, steps, skills, opt = (np.asarray(x).reshape(-1) for x in (success, steps, skills, opt))
    n, k = success.size, int(success.sum())
    spl = success * opt / np.maximum(steps, opt)
    lo, hi = wilson(k, n)
    out = {"n": n, "success": k / n, "ci95": [lo, hi], "spl": float(spl.mean()),
           "mean_skills": float(skills.mean()), "mean_steps": float(steps.mean())}
    if per_seed is not None:
        out["per_seed"] = [round(float(x), 4) for x in per_seed]
    if last_skill is not None and names is not None:
        ended = np.asarray(last_skill).reshape(-1)[~success.astype(bool)]
        out["failed_last_skill"] = {names[i]: int((ended == i).sum()) for i in np.unique(ended) if i >= 0}
    return out
