"""The scripted goal solver: move orders on hand-made goals, and goals reached on real scenes (C MuJoCo)."""

import jax
import numpy as np
import pytest

import envs.manip as manip
from envs.manip import goals, solver
from envs.manip.cskill import CSkillStep


def _must(n, edges):
    m = np.zeros((n, n), bool)
    for a, b in edges:
        m[a, b] = m[b, a] = True
    return m


def test_plan_moves_around_and_chains():
    around = _must(10, [(4, j) for j in (0, 2, 7)])
    assert solver.plan_moves(around) == [(0, 4), (2, 4), (7, 4)]
    chain = _must(10, [(1, 3), (3, 5), (5, 8)])  # 1-3-5-8: the root is the first busiest (3)
    moves = solver.plan_moves(chain)
    assert moves == [(1, 3), (5, 3), (8, 5)]
    # every relation is covered, and each mover moves once, after its anchor was placed or is the root
    placed = {3}
    for mover, anchor in moves:
        assert anchor in placed and mover not in placed
        placed.add(mover)
    two = _must(10, [(0, 1), (6, 9)])
    assert sorted(solver.plan_moves(two)) == [(1, 0), (9, 6)]
    assert solver.plan_moves(np.zeros((10, 10), bool)) == []


def test_plan_moves_rejects_asymmetric():
    m = np.zeros((10, 10), bool)
    m[0, 1] = True
    with pytest.raises(ValueError, match="symmetric"):
        solver.plan_moves(m)


def test_solver_reaches_o5_goals():
    env = manip.make("Tabletop-O5")
    states, kind, must = jax.jit(jax.vmap(env.sample_task))(jax.random.split(jax.random.PRNGKey(7), 4))
    end, reached, used = solver.solve(env, CSkillStep(env, threads=2), states, np.asarray(must))
    check = np.asarray(jax.vmap(env.goal_reached)(end, must))
    np.testing.assert_array_equal(reached, check)
    assert reached.mean() >= 3 / 4, (reached, np.asarray(kind))
    edges = np.asarray(must).sum((1, 2)) // 2
    assert np.all(used >= np.minimum(edges, 1))  # every goal here needed at least one move
    assert set(np.asarray(kind).tolist()) <= set(range(len(goals.GOAL_KINDS)))
