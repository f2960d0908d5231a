"""Oracle step counts against an independent pose BFS; exact values against executed returns;
the SMDP executor's contract (vmap, invalid skills, modes, horizon, termination)."""

from collections import deque

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from envs.maze import constants as C
from tests.maze.test_core import room, state_of
from vfs_jax.skills import GAMMA, OraclePolicy, Skill, default_library, exact_values, execute, index

LIB = default_library()
POLICY = OraclePolicy(LIB)


def _layouts(name, n, steps=30, seed=0, open_doors=False):
    """States along random walks (so doors get opened and objects carried), one per layout;
    `open_doors` opens every door first (so far targets become reachable)."""
    env = M.make(name)

    def walk(key):
        k1, k2 = jax.random.split(key)
        s = env.reset(k1)
        if open_doors:
            g = s.grid
            s = s.replace(grid=g.at[..., 2].set(jnp.where(g[..., 0] == C.DOOR, C.OPEN, g[..., 2]).astype(jnp.uint8)))
        acts = jax.random.choice(k2, 7, (steps,), p=jnp.array([0.15, 0.15, 0.4, 0.1, 0.05, 0.15, 0.0]))
        return jax.lax.scan(lambda s, a: (env.step(s, a).state, None), s, acts)[0]

    return jax.jit(jax.vmap(walk))(jax.random.split(jax.random.PRNGKey(seed), n))


def _pose_bfs(grid, pos, d, target_type):
    """Independent reference: fewest left/right/forward actions to face a cell of `target_type`,
    walking only over empty cells and open doors."""
    t = grid[..., 0]
    passable = (t == C.EMPTY) | ((t == C.DOOR) & (grid[..., 2] == C.OPEN)) | (t == C.FLOOR)
    start = (int(pos[0]), int(pos[1]), int(d))
    dist = {start: 0}
    q = deque([start])
    while q:
        x, y, k = q.popleft()
        dx, dy = C.DIR_TO_VEC[k]
        if t[x + dx, y + dy] == target_type:
            return dist[(x, y, k)]
        nxt = [(x, y, (k + 1) % 4), (x, y, (k + 3) % 4)]
        if passable[x + dx, y + dy]:
            nxt.append((x + dx, y + dy, k))
        for n in nxt:
            if n not in dist:
                dist[n] = dist[(x, y, k)] + 1
                q.append(n)
    return None


@pytest.mark.parametrize("name,target", [("MultiRoom-N4-S5", "GoTo(goal)"), ("KeyCorridor-S6R3", "GoTo(key)"),
                                         ("KeyCorridor-S6R3", "GoTo(ball)")])
def test_goto_steps_equal_pose_bfs(name, target):
    states = _layouts(name, 24, open_doors=True)
    z = np.asarray(jax.jit(jax.vmap(lambda s: exact_values(s, LIB)))(states))[:, index(LIB, target)]
    obj = {"GoTo(goal)": C.GOAL, "GoTo(key)": C.KEY, "GoTo(ball)": C.BALL}[target]
    checked = 0
    for i in range(24):
        s = jax.tree.map(lambda x: x[i], states)
        if int(s.carrying[0]) != 0:
            continue
        ref = _pose_bfs(np.asarray(s.grid), np.asarray(s.agent_pos), int(s.agent_dir), obj)
        extra = 1 if obj == C.GOAL else 0  # GoTo(goal) steps onto it
        want = 0.0 if ref is None or ref + extra > 50 else GAMMA ** (ref + extra)
        assert z[i] == pytest.approx(want, rel=1e-5), f"layout {i}: value {z[i]} vs BFS {ref}"
        checked += ref is not None
    assert checked >= 10


@pytest.mark.parametrize("name", ["MultiRoom-N6", "KeyCorridor-S3R3"])
def test_exact_values_equal_executed_returns(name):
    """The oracle is deterministic, so the Monte-Carlo return of one execution is exact:
    gamma ** steps on success, 0 otherwise (1 for a skill already achieved)."""
    env = M.make(name)
    states = _layouts(name, 16, steps=25, seed=1)
    z = jax.jit(jax.vmap(lambda s: exact_values(s, LIB)))(states)

    @jax.jit
    def returns(s):
        def one(k):
            r = execute(env, s, k, POLICY, LIB)
            already = exact_values(s, LIB)[k] == 1.0
            ret = jnp.where(r.success, GAMMA ** r.steps.astype(jnp.float32), 0.0)
            return jnp.where(already, 1.0, ret), r.done

        return jax.vmap(one)(jnp.arange(len(LIB)))

    ret, done = jax.vmap(returns)(states)
    ret, done, z = np.asarray(ret), np.asarray(done), np.asarray(z)
    ok = ~done | (z == 0)  # an execution cut by the episode's end is not a full return
    np.testing.assert_allclose(ret[ok], z[ok], rtol=1e-5)
    assert (z[ok] > 0).sum() >= 16 and ((z > 0) & (z < 1)).any(axis=0).sum() >= 2


def test_invalid_skill_changes_nothing_but_the_step_count():
    env = M.make("MultiRoom-N2-S4")
    s = env.reset(jax.random.PRNGKey(0))
    k = index(LIB, "UnlockDoor")
    assert float(exact_values(s, LIB)[k]) == 0.0
    r = jax.jit(lambda s: execute(env, s, k, POLICY, LIB))(s)
    assert int(r.steps) == 1 and not bool(r.success) and float(r.reward) == 0.0
    np.testing.assert_array_equal(r.state.grid, s.grid)
    np.testing.assert_array_equal(r.state.agent_pos, s.agent_pos)
    assert int(r.state.step_count) == int(s.step_count) + 1


def test_executor_vmap_equals_single_and_modes_agree():
    env = M.make("KeyCorridor-S3R3")
    states = _layouts("KeyCorridor-S3R3", 16, seed=2)
    skills = jnp.arange(16) % len(LIB)
    run = lambda mode: jax.jit(jax.vmap(lambda s, k: execute(env, s, k, POLICY, LIB, mode)))(states, skills)
    batched, scanned = run("while"), run("scan")
    for a, b in zip(jax.tree.leaves(batched), jax.tree.leaves(scanned), strict=True):
        np.testing.assert_array_equal(a, b)
    single = jax.jit(lambda s, k: execute(env, s, k, POLICY, LIB))
    for i in range(16):
        r = single(jax.tree.map(lambda x: x[i], states), skills[i])
        for a, b in zip(jax.tree.leaves(r), jax.tree.leaves(batched), strict=True):
            np.testing.assert_array_equal(a, b[i])
    with pytest.raises(ValueError, match="mode"):
        execute(env, jax.tree.map(lambda x: x[0], states), 0, POLICY, LIB, mode="for")


def test_executor_stops_at_tau_and_at_episode_end():
    g = room(30, 3)
    g[28, 1] = (C.BALL, C.GREEN, 0)
    short = (Skill("GoTo(ball)", "goto", C.BALL, tau=30),)
    env = M.make("MultiRoom-N2-S4")
    s = state_of(g, max_steps=100)
    r = execute(env, s, 0, OraclePolicy(short), short)
    assert int(r.steps) == 26 and bool(r.success)
    # the episode budget cuts the skill short: truncated after 5 low-level steps
    r2 = execute(env, s.replace(max_steps=jnp.int32(5)), 0, OraclePolicy(short), short)
    assert int(r2.steps) == 5 and bool(r2.done) and not bool(r2.success)
    # a skill that needs more than tau steps cannot run: one step, nothing happens
    tiny = (Skill("GoTo(ball)", "goto", C.BALL, tau=10),)
    r3 = execute(env, s, 0, OraclePolicy(tiny), tiny)
    assert int(r3.steps) == 1 and not bool(r3.success)
