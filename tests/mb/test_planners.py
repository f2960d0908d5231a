"""Planners on hand-made models whose answers are known: random shooting picks the best of its K
sequences, exhaustive agreement at H = 1, CEM and MPPI beat random shooting on a combination problem."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vfs_jax.mb.planners import PlannerConfig, make_plan, rollout_costs, squared_distance

N = 8


def additive(params, x, o):
    """x' = x + D[o]: each skill adds its own fixed vector."""
    return x + params[o]


def _table(seed=0, dim=3):
    return jax.random.normal(jax.random.PRNGKey(seed), (N, dim))


def test_random_shooting_picks_best_of_its_candidates():
    cfg = PlannerConfig("random", candidates=50, horizon=4)
    D = _table()
    goal = D[1] + D[2] + D[2] + D[5]
    valid = jnp.ones(N, bool)
    info = jax.jit(make_plan(cfg, additive))(D, jax.random.PRNGKey(0), jnp.zeros(3), goal, valid)
    costs = np.asarray(rollout_costs(additive, squared_distance, cfg, D, jnp.zeros(3), goal, info.candidates))
    np.testing.assert_allclose(costs, info.costs, rtol=1e-5)
    best = int(np.argmin(costs))
    np.testing.assert_array_equal(info.sequence, info.candidates[best])
    assert int(info.skill) == int(info.candidates[best, 0])
    np.testing.assert_allclose(float(info.cost), costs.min(), rtol=1e-5)
    # the cost of the returned sequence, recomputed by hand
    x = sum(np.asarray(D[int(o)]) for o in info.sequence)
    np.testing.assert_allclose(float(info.cost), ((x - np.asarray(goal)) ** 2).sum(), rtol=1e-4)


def test_one_step_matches_exhaustive_search_and_respects_valid():
    D = _table(1)
    goal = D[6] * 1.0
    valid = jnp.ones(N, bool).at[6].set(False)  # the exact answer is not allowed
    cfg = PlannerConfig("random", candidates=400, horizon=1)
    info = make_plan(cfg, additive)(D, jax.random.PRNGKey(2), jnp.zeros(3), goal, valid)
    brute = min((o for o in range(N) if o != 6), key=lambda o: float(((D[o] - goal) ** 2).sum()))
    assert int(info.skill) == brute
    assert not np.any(np.asarray(info.candidates) == 6)


def test_vmapped_plans_over_episodes():
    D = _table(2)
    cfg = PlannerConfig("cem", candidates=20, horizon=3, iterations=2, elites=4)
    plan = jax.jit(jax.vmap(make_plan(cfg, additive), in_axes=(None, 0, 0, 0, 0)))
    goals = jnp.stack([D[0] + D[1] + D[2], D[3] * 3])
    info = plan(D, jax.random.split(jax.random.PRNGKey(0), 2), jnp.zeros((2, 3)), goals, jnp.ones((2, N), bool))
    assert info.sequence.shape == (2, 3) and info.candidates.shape == (2, 20, 3)


def _lock_costs(kind, keys, **kw):
    """A combination lock: 12 skills, each adds its one-hot; the goal is 6 distinct skills once each."""
    n, h = 12, 6
    D = jnp.eye(n)
    goal = jnp.zeros(n).at[jnp.array([0, 2, 4, 6, 8, 10])].set(1.0)
    cfg = PlannerConfig(kind, candidates=50, horizon=h, **kw)
    plan = jax.jit(jax.vmap(make_plan(cfg, additive), in_axes=(None, 0, None, None, None)))
    return np.asarray(plan(D, keys, jnp.zeros(n), goal, jnp.ones(n, bool)).cost)


def test_cem_and_mppi_beat_random_shooting_on_a_combination_lock():
    keys = jax.random.split(jax.random.PRNGKey(0), 32)
    rs = _lock_costs("random", keys)
    rs_same_budget = _lock_costs("random", keys, iterations=6)  # random shooting ignores iterations: K only
    cem = _lock_costs("cem", keys, iterations=6, elites=5)
    mppi = _lock_costs("mppi", keys, iterations=6)
    np.testing.assert_array_equal(rs, rs_same_budget)
    assert cem.mean() < 0.5 * rs.mean(), (cem.mean(), rs.mean())
    assert mppi.mean() < 0.7 * rs.mean(), (mppi.mean(), rs.mean())


@pytest.mark.parametrize("kw, field", [({"kind": "bogus"}, "kind"), ({"candidates": 0}, "candidates"),
                                       ({"elites": 60}, "elites"), ({"cost": "mean"}, "cost"),
                                       ({"smoothing": 0.0}, "smoothing")])
def test_config_errors_name_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        PlannerConfig(**kw)


def test_min_cost_sees_the_goal_along_the_way():
    D = jnp.eye(2)
    goal = jnp.array([1.0, 0.0])
    seqs = jnp.array([[0, 1], [1, 1]])
    final = rollout_costs(additive, squared_distance, PlannerConfig(horizon=2), D, jnp.zeros(2), goal, seqs)
    least = rollout_costs(additive, squared_distance, PlannerConfig(horizon=2, cost="min"), D, jnp.zeros(2), goal, seqs)
    np.testing.assert_allclose(final, [1.0, 5.0])
    np.testing.assert_allclose(least, [0.0, 2.0])
    total = rollout_costs(additive, squared_distance, PlannerConfig(horizon=2, cost="sum"), D, jnp.zeros(2), goal, seqs)
    np.testing.assert_allclose(total, [1.0, 7.0])


def test_beam_search_is_exhaustive_when_wide_and_solves_the_lock():
    """With a beam as wide as every sequence of H = 2 it returns the exhaustive optimum (its reported cost is the
    sequence's own cost, recomputed); it skips invalid skills; a beam of 4 opens the combination lock exactly,
    where random shooting does not; every cost kind runs."""
    import itertools

    D = _table(3)
    goal = D[1] + D[4] + 0.3
    valid = jnp.ones(N, bool).at[4].set(False)
    for cost in ("final", "min", "sum"):
        cfg = PlannerConfig("beam", horizon=2, beam=N * N, cost=cost)
        info = jax.jit(make_plan(cfg, additive))(D, jax.random.PRNGKey(0), jnp.zeros(3), goal, valid)
        seqs = jnp.asarray([s for s in itertools.product(range(N), repeat=2) if 4 not in s], jnp.int32)
        brute = np.asarray(rollout_costs(additive, squared_distance, cfg, D, jnp.zeros(3), goal, seqs))
        np.testing.assert_allclose(float(info.cost), brute.min(), rtol=1e-5)
        own = rollout_costs(additive, squared_distance, cfg, D, jnp.zeros(3), goal, info.sequence[None])
        np.testing.assert_allclose(float(own[0]), float(info.cost), rtol=1e-5)
        assert 4 not in np.asarray(info.sequence) and int(info.skill) == int(info.sequence[0])
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    beam = _lock_costs("beam", keys, beam=4, cost="sum")
    final = _lock_costs("beam", keys, beam=4)
    assert np.allclose(final, 0.0) and beam.max() < _lock_costs("random", keys, cost="sum").min()
    with pytest.raises(ValueError, match="beam"):
        PlannerConfig("beam", beam=0)
