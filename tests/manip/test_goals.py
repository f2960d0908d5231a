"""Near-relations and semantic goals on hand-built object positions."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.manip import goals
from envs.manip.objects import OBJECTS, object_index

R = goals.RADII


def line_xy(gaps_between):
    """Objects 0..k on the x axis with the given footprint gaps between consecutive ones; the rest far away."""
    xy = np.stack([np.arange(goals.N) * 1.0 + 10.0, np.zeros(goals.N)], -1)
    x = 0.0
    for i, g in enumerate(gaps_between):
        xy[i] = (x, 0.0)
        x += R[i] + g + R[i + 1]
    xy[len(gaps_between)] = (x, 0.0)
    return jnp.asarray(xy, jnp.float32)


def test_radius_and_half_height_by_shape():
    bowl, apple, can = (OBJECTS[object_index(n)] for n in ("bowl", "apple", "can"))
    assert bowl.radius == pytest.approx(np.hypot(0.05, 0.05)) and bowl.half_height == 0.025
    assert apple.radius == 0.035 and apple.half_height == 0.035
    assert can.radius == pytest.approx(0.055) and can.half_height == 0.030


def test_near_threshold_is_the_footprint_gap():
    xy = line_xy([0.049, 0.051])
    near = np.asarray(goals.near_matrix(xy, jnp.ones(goals.N, bool)))
    g = np.asarray(goals.gaps(xy))
    assert g[0, 1] == pytest.approx(0.049, abs=1e-5) and g[1, 2] == pytest.approx(0.051, abs=1e-5)
    assert near[0, 1] and near[1, 0] and not near[1, 2] and not near[0, 0]
    absent = jnp.ones(goals.N, bool).at[1].set(False)
    assert not np.asarray(goals.near_matrix(xy, absent))[0, 1]


def test_around_and_groups_goals():
    present = jnp.zeros(goals.N, bool).at[jnp.array([0, 2, 3, 5])].set(True)
    must = np.asarray(goals.around(jnp.int32(2), present))
    assert must.sum() == 6 and must[2, [0, 3, 5]].all() and must[[0, 3, 5], 2].all()
    assign = jnp.array([0, -1, 1, 0, -1, 0, -1, -1, -1, -1])
    g = np.asarray(goals.groups(assign, present))
    expect = {(0, 3), (3, 5)}
    assert {(i, j) for i, j in zip(*np.nonzero(np.triu(g)), strict=False)} == expect


def test_satisfied_on_a_hand_built_chain():
    present = jnp.zeros(goals.N, bool).at[jnp.arange(3)].set(True)
    must = goals.groups(jnp.array([0, 0, 0] + [-1] * 7), present)
    assert bool(goals.satisfied(must, line_xy([0.01, 0.02]), present))
    assert not bool(goals.satisfied(must, line_xy([0.01, 0.08]), present))
    # a goal that names an absent object is never satisfied
    must_absent = must.at[0, 4].set(True).at[4, 0].set(True)
    assert not bool(goals.satisfied(must_absent, line_xy([0.01, 0.02]), present))


def test_sampled_goals_name_only_present_objects_and_every_object():
    keys = jax.random.split(jax.random.PRNGKey(0), 200)
    present = jax.vmap(lambda k: jnp.zeros(goals.N, bool).at[jax.random.permutation(k, goals.N)[:5]].set(True))(keys)
    kind, must = jax.jit(jax.vmap(goals.sample_goal))(keys, present)
    kind, must, present = map(np.asarray, (kind, must, present))
    assert set(kind) == set(range(len(goals.GOAL_KINDS)))
    for k, m, p in zip(kind, must, present, strict=False):
        assert (m == m.T).all() and not m.diagonal().any()
        assert not m[~p].any() and not m[:, ~p].any()
        involved = m.any(1)
        if goals.GOAL_KINDS[k] == "around":
            assert involved[p].all()
        assert involved.sum() >= 2
    assert "~" in goals.describe(int(kind[0]), must[0])
