"""Z(s) with oracle critics equals the exact values; the scripted ceiling solves every task;
the BFS-optimal step count equals an exhaustive search over the real dynamics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from envs.maze import constants as C
from envs.maze.bfs import optimal_steps
from experiments.oracle_ceiling import run_task
from tests.marks import ci_cases
from tests.skills.test_oracle_executor import _layouts
from vfs_jax.repr import OracleCritics
from vfs_jax.skills import default_library, exact_values
from vfs_jax.vfs import skill_obs, vfs

LIB = default_library()


def test_vfs_with_oracle_critics_equals_exact_values():
    states = _layouts("KeyCorridor-S3R3", 32, steps=20, seed=3)
    obs = jax.vmap(skill_obs)(states)
    z = np.asarray(vfs(OracleCritics(LIB), obs))
    ref = np.asarray(jax.jit(jax.vmap(lambda s: exact_values(s, LIB)))(states))
    assert z.shape == (32, 13) and z.dtype == np.float32
    under = np.asarray(jax.vmap(lambda s: s.grid[s.agent_pos[0], s.agent_pos[1], 0])(states))
    visible = (under != C.DOOR) & (under != C.GOAL)  # the image hides the cell under the agent
    assert visible.sum() >= 16
    np.testing.assert_allclose(z[visible], ref[visible], rtol=1e-6)
    one = np.asarray(vfs(OracleCritics(LIB), jax.tree.map(lambda x: x[0], obs)))
    np.testing.assert_allclose(one, z[0])
    grid2 = jax.tree.map(lambda x: x.reshape((4, 8) + x.shape[1:]), obs)  # two leading dims
    np.testing.assert_array_equal(np.asarray(vfs(OracleCritics(LIB), grid2)), z.reshape(4, 8, 13))


def test_skill_obs_accepts_batched_states():
    states = _layouts("MultiRoom-N2-S4", 6, steps=5, seed=1)
    batched = skill_obs(states)
    mapped = jax.vmap(skill_obs)(states)
    for a, b in zip(jax.tree.leaves(batched), jax.tree.leaves(mapped), strict=True):
        np.testing.assert_array_equal(a, b)
    two = skill_obs(jax.tree.map(lambda x: x.reshape((2, 3) + x.shape[1:]), states))
    assert two.image.shape == (2, 3, 25, 25, 3) and two.carrying.shape == (2, 3, 2)
    np.testing.assert_array_equal(two.image.reshape(batched.image.shape), batched.image)


@pytest.mark.parametrize("name", ci_cases(M.PAPER_TASKS, ("MultiRoom-N2-S4", "KeyCorridor-S3R3")))
def test_scripted_ceiling_solves_the_task(name):
    r = run_task(name, episodes=24, seed=5)
    assert r["success"] >= 0.99, r
    assert r["mean_steps"] >= r["mean_optimal_steps"] - 1e-6  # nothing beats the optimum


def _exhaustive_optimum(env, state, max_depth=60):
    """Breadth-first search over the real step function: each layer's frontier (padded to a power of
    two, so few shapes compile) is stepped with every action in one jitted call."""
    step = jax.jit(jax.vmap(lambda s, a: env.step(s, a)))

    def rows(s):
        g = np.asarray(s.grid).reshape(s.grid.shape[0], -1)
        extra = np.concatenate([np.asarray(s.agent_pos), np.asarray(s.agent_dir)[:, None], np.asarray(s.carrying)], 1)
        return np.concatenate([g, extra.astype(np.uint8)], 1)

    frontier = jax.tree.map(lambda x: x[None], state)
    seen = {rows(frontier)[0].tobytes()}
    for depth in range(1, max_depth + 1):
        n = frontier.grid.shape[0]
        size = 1 << max(0, (n * 6 - 1).bit_length())
        idx = np.minimum(np.arange(size) // 6, n - 1)
        acts = jnp.asarray(np.arange(size) % 6, jnp.int32)  # `done` (6) never helps
        ts = step(jax.tree.map(lambda x: x[idx], frontier), acts)
        if np.asarray(ts.terminated & (ts.reward > 0))[: n * 6].any():
            return depth
        keep = []
        for i, r in enumerate(rows(ts.state)[: n * 6]):
            k = r.tobytes()
            if k not in seen:
                seen.add(k)
                keep.append(i)
        frontier = jax.tree.map(lambda x: x[np.asarray(keep)], ts.state)
    return None


@pytest.mark.parametrize("name", ci_cases(["MultiRoom-N2-S4", "DoorKey-8x8"], ("MultiRoom-N2-S4",)))  # DoorKey: ~2 min
def test_optimal_steps_equal_exhaustive_search(name):
    env = M.make(name)
    opt = jax.jit(lambda s: optimal_steps(s, env.plan))
    for seed in range(3):
        s = env.reset(jax.random.PRNGKey(seed))
        assert int(opt(s)) == _exhaustive_optimum(env, s), f"{name} seed {seed}"


def test_optimal_steps_rejects_unknown_plan():
    with pytest.raises(ValueError, match="plan"):
        optimal_steps(M.make("DoorKey-8x8").reset(jax.random.PRNGKey(0)), "teleport")


@pytest.mark.slow
@pytest.mark.parametrize("name", M.PAPER_TASKS)
def test_scripted_ceiling_full_size(name):
    """The issue's bar at full size: >= 99% of 1000 layouts (`make test-slow`, not run by CI)."""
    assert run_task(name, episodes=1000, seed=0)["success"] >= 0.99
