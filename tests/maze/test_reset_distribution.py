"""Our layout generators against minigrid's: every statistic's mean within 4 standard errors."""

import jax
import numpy as np
import pytest

import envs.maze as M
from envs.maze import constants as C
from envs.maze.bfs import is_solvable
from tests.maze.conftest import batched_reset
from tests.maze.helpers import full_obs, layout_stats

N = 500


def _target(name):
    return C.BALL if name.startswith("KeyCorridor-") else C.GOAL  # KeyCorridorGoal ends on the goal


def _ours(name, n=N, seed=7, pooled=False):
    env = M.make(name)
    if pooled:
        states = jax.jit(env.reset_batch, static_argnums=1)(jax.random.PRNGKey(seed), n)
    else:
        states = batched_reset(name)(jax.random.split(jax.random.PRNGKey(seed), n))
    obs = np.asarray(jax.vmap(env.observe)(states))
    return states, [layout_stats(o, _target(name)) for o in obs]


def _theirs(name, n=N):
    mg = M.make_minigrid(name)
    out = []
    for seed in range(n):
        mg.reset(seed=10_000 + seed)
        out.append(layout_stats(full_obs(mg), _target(name)))
    return out


CASES = [(n, False) for n in M.NAMES] + [(n, True) for n in M.NAMES if n.startswith("MultiRoom")]


@pytest.mark.parametrize("name,pooled", CASES)
def test_reset_distribution_matches_minigrid(name, pooled):
    """`pooled` checks `Env.reset_batch` (MultiRoom's pooled restarts) instead of `vmap(reset)`."""
    _, ours = _ours(name, pooled=pooled)
    theirs = _theirs(name)
    failures = []
    for stat in ours[0]:
        a = np.array([s[stat] for s in ours], float)
        b = np.array([s[stat] for s in theirs], float)
        se = np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
        diff = abs(a.mean() - b.mean())
        if (se == 0 and diff > 0) or (se > 0 and diff > 4 * se):
            failures.append(f"{stat}: ours {a.mean():.3f} vs minigrid {b.mean():.3f} (se {se:.3f})")
    assert not failures, f"{name}: " + "; ".join(failures)


@pytest.mark.parametrize("name,pooled", CASES)
def test_every_layout_is_solvable(name, pooled):
    states, stats = _ours(name, n=N, seed=11, pooled=pooled)
    ok = np.asarray(jax.jit(jax.vmap(is_solvable))(states))
    assert ok.all(), f"{name}: {np.flatnonzero(~ok)[:10]} unsolvable"
    assert all(s["path_len"] > 0 for s in stats)
    # the generator's invariants: room counts as configured, the agent never starts on an object
    env = M.make(name)
    if name.startswith("MultiRoom"):
        n_rooms = int(name.split("-N")[1].split("-")[0])
        assert all(s["rooms"] == n_rooms and s["doors"] == n_rooms - 1 for s in stats)
    assert np.all(np.asarray(states.step_count) == 0)
    assert np.all(np.asarray(states.max_steps) == env.max_steps)


def test_solvability_oracle_detects_unsolvable(key):
    """The oracle is not vacuous: walling the goal in, or hiding the key, makes a layout unsolvable."""
    env = M.make("DoorKey-8x8")
    s = env.reset(key)
    assert bool(is_solvable(s))
    g = s.grid
    for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        g = g.at[6 + dx, 6 + dy].set(np.array([C.WALL, C.GREY, 0], np.uint8))
    assert not bool(is_solvable(s.replace(grid=g)))
    no_key = np.where(np.asarray(s.grid[..., 0] == C.KEY)[..., None], np.array([C.EMPTY, 0, 0], np.uint8), s.grid)
    assert not bool(is_solvable(s.replace(grid=no_key)))
