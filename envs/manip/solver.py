"""A scripted goal solver: reaches a semantic goal with the MoveANearB skills, so goal scenes are physical.

The planner's goal observation (issue "VFS-MB") is the camera image of a scene that satisfies the goal,
reached from the start scene by the skills themselves. The solver walks the goal's relation graph
breadth-first from its busiest object and moves each other object next to its parent in that tree
(`plan_moves`); a child is only moved after its parent has been placed, so a move never undoes an
earlier required relation. Moves that failed or were knocked loose are retried in up to `repairs` more
passes over the unmet relations. The skills run through any batched step function (MJX or C MuJoCo).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from envs.manip import skills


def plan_moves(must: np.ndarray) -> list[tuple[int, int]]:
    """(mover, anchor) pairs, in order, covering every relation of `must` (bool[N, N], symmetric)."""
    must = np.asarray(must, bool)
    if must.ndim != 2 or must.shape[0] != must.shape[1] or not np.array_equal(must, must.T):
        raise ValueError(f"plan_moves needs a symmetric square relation matrix, got shape {must.shape}")
    degree = must.sum(1)
    seen = np.zeros(len(must), bool)
    moves = []
    for root in np.argsort(-degree, kind="stable"):
        if seen[root] or degree[root] == 0:
            continue
        seen[root] = True
        queue = [int(root)]
        while queue:
            p = queue.pop(0)
            for c in np.flatnonzero(must[p] & ~seen):
                seen[c] = True
                moves.append((int(c), p))
                queue.append(int(c))
    return moves


def solve(env, step, states, must: np.ndarray, repairs: int = 2):
    """Run the solver on a batch: (end states, reached bool[n], skills executed int[n]).

    `step(states, skill_ids)` is a batched skill step (`CSkillStep(env)` or `jax.jit(jax.vmap(env.step))`);
    skill -1 is a no-op. `must` is bool[n, N, N]."""
    must = np.asarray(must, bool)
    n = must.shape[0]
    near = lambda s: np.asarray(_near(env)(s))
    used = np.zeros(n, np.int32)
    queues = [[skills.skill_index(a, b) for a, b in plan_moves(m)] for m in must]
    for _ in range(repairs + 1):
        length = max((len(q) for q in queues), default=0)
        for t in range(length):
            ids = np.array([q[t] if t < len(q) else -1 for q in queues], np.int32)
            states, _ = step(states, jnp.asarray(ids))
            used += ids >= 0
        nr = near(states)
        unmet = [[(a, b) for a, b in plan_moves(m) if not nr[i][a, b]] for i, m in enumerate(must)]
        queues = [[skills.skill_index(a, b) for a, b in u] for u in unmet]
        if not any(queues):
            break
    reached = np.array([np.all(~m | nr[i]) for i, m in enumerate(must)])
    return states, reached, used


@functools.lru_cache(maxsize=None)
def _near(env):
    """The jitted batched `env.near` (one per env)."""
    return jax.jit(jax.vmap(env.near))
