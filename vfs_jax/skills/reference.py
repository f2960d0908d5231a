"""The first oracle, kept as the test reference for the fast one in `oracle.py`: a multi-source reverse
BFS as a min-plus relaxation over int32[W, H, 4] distances, one map per skill, run tau times.

Slow (eight maps per Z(s), ~600 SMDP transitions/s at batch 1024 on two cores) but simple enough to
check by eye; `tests/skills/test_fast_oracle.py` holds the fast oracle's values and actions equal to it.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from envs.maze import constants as C
from envs.maze.grid import per_direction, shift
from vfs_jax.skills.library import GAMMA, Skill
from vfs_jax.skills.oracle import (
    INF,
    OraclePolicy,
    launch_mask,
    library_arrays,
    nav_passable,
    param,
    precondition,
    success,
)

_DIRS = jnp.asarray(C.DIR_TO_VEC)


def distance_map(state, kind, obj, iters: int):
    """int32[W, H, 4]: low-level steps to reach a launch pose (INF beyond `iters`)."""
    launch = launch_mask(state, kind, obj)
    passable = nav_passable(state.grid)
    fwd_ok = per_direction(passable, False)  # moving forward from (x, y, d) needs the cell in front passable

    def relax(_, d):
        fwd = jnp.stack([shift(d[..., i], int(dx), int(dy), INF) for i, (dx, dy) in enumerate(C.DIR_TO_VEC)], 2)
        fwd = jnp.where(fwd_ok, fwd, INF)
        turn = jnp.minimum(jnp.roll(d, 1, axis=2), jnp.roll(d, -1, axis=2))
        return jnp.minimum(d, jnp.minimum(fwd, turn) + 1)

    return jax.lax.fori_loop(0, iters, relax, jnp.where(launch, 0, INF))


def oracle_action(state, dist, final):
    """The BFS-optimal next action: the final action at a launch pose, else the first of forward,
    left, right that lowers the distance."""
    x, y, d = state.agent_pos[0], state.agent_pos[1], state.agent_dir
    here = dist[x, y, d]
    dx, dy = _DIRS[d][0], _DIRS[d][1]
    w, h = dist.shape[:2]
    fx, fy = jnp.clip(x + dx, 0, w - 1), jnp.clip(y + dy, 0, h - 1)
    fwd = jnp.where(nav_passable(state.grid)[fx, fy], dist[fx, fy, d], INF)
    left, right = dist[x, y, (d + 3) % 4], dist[x, y, (d + 1) % 4]
    nav = jnp.select([fwd < here, left < here], [C.FORWARD, C.LEFT], jnp.where(right < here, C.RIGHT, C.DONE))
    return jnp.where(here == 0, jnp.where(final >= 0, final, C.DONE), nav).astype(jnp.int32)


def skill_steps(state, params: dict, skill):
    """(already succeeded, can run, n): the oracle's step count n for skill id `skill`."""
    kind, obj, tau = (param(params, k, skill) for k in ("kind", "obj", "tau"))
    done = success(state, kind, obj)
    dist = distance_map(state, kind, obj, int(params["tau"].max()))
    nav = dist[state.agent_pos[0], state.agent_pos[1], state.agent_dir]
    n = nav + (param(params, "final", skill) >= 0).astype(jnp.int32)
    reach = jnp.where(param(params, "navigates", skill), nav < INF, nav == 0)
    can_run = ~done & precondition(state, kind, obj) & reach & (n <= tau)
    return done, can_run, jnp.where(done, 0, n)


def exact_values(state, library: tuple[Skill, ...], gamma: float = GAMMA):
    """float32[k]: V*_o(s) = gamma ** n for every skill of the library, one reverse BFS per skill."""
    params = library_arrays(library)

    def value(i):
        done, can_run, n = skill_steps(state, params, i)
        return jnp.where(done, 1.0, jnp.where(can_run, gamma ** n.astype(jnp.float32), 0.0))

    return jax.vmap(value)(jnp.arange(len(library))).astype(jnp.float32)


@dataclass(frozen=True)
class ReferencePolicy(OraclePolicy):
    """The first oracle policy: one int32 reverse-BFS distance map per execution, greedy descent on it."""

    def begin(self, state, skill):
        p = library_arrays(self.library)
        return distance_map(state, param(p, "kind", skill), param(p, "obj", skill), int(p["tau"].max()))

    def act(self, ctx, state, skill):
        return oracle_action(state, ctx, param(library_arrays(self.library), "final", skill))
