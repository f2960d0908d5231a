"""The learned-skill machinery: value iteration over poses, the mixed policy, start states, traces."""

import dataclasses

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from envs.maze import constants as C
from envs.maze.grid import front_cells
from vfs_jax.nets import NAV_ACTIONS, agent_pose, blank_agent, pad_grid, value_iteration
from vfs_jax.rl.policy_eval import skill_returns
from vfs_jax.skills import OraclePolicy, default_library, oracle
from vfs_jax.skills.executor import execute
from vfs_jax.skills.learned import LearnedPolicy, SkillNet, goto_ids
from vfs_jax.skills.starts import TASKS, StartSampler, filled
from vfs_jax.vfs import skill_obs

LIB = default_library()
ENV = M.make("MultiRoom-N4-S5")


@pytest.mark.parametrize("seed", range(4))
def test_value_iteration_on_exact_maps_is_the_oracle(seed):
    """Given the true achieved / passable maps, value iteration gives gamma ** BFS steps and its greedy
    moves reach the goal in exactly the oracle's number of steps."""
    s = ENV.reset(jax.random.PRNGKey(seed))
    k = LIB.index(next(sk for sk in LIB if sk.name == "GoTo(door)"))
    a = oracle.launch_mask(s, oracle.GOTO, C.DOOR).astype(jnp.float32)
    p = oracle.nav_passable(front_cells(s.grid)).astype(jnp.float32)
    v, q = value_iteration(a, jnp.zeros_like(a), p, 0.99, 50)
    x, y, d = (int(t) for t in (s.agent_pos[0], s.agent_pos[1], s.agent_dir))
    exact = float(oracle.exact_values(s, LIB)[k])
    assert abs(float(v[x, y, d]) - exact) < 1e-5
    st, n = s, 0
    while not bool(oracle.success(st, oracle.GOTO, C.DOOR)) and n < 50:
        st = ENV.step(st, NAV_ACTIONS[int(jnp.argmax(q[st.agent_pos[0], st.agent_pos[1], st.agent_dir]))]).state
        n += 1
    assert exact == pytest.approx(0.99 ** n, rel=1e-5)
    # the critics' reading (max, blocked = 0, early stop) is the same on exact maps
    for kw in ({"combine": "max", "blocked": "zero"}, {"combine": "max", "blocked": "zero", "tol": 1e-6}):
        v2, _ = value_iteration(a, jnp.zeros_like(a), p, 0.99, 50, **kw)
        np.testing.assert_allclose(np.asarray(v2), np.asarray(v), atol=1e-6)


def test_value_iteration_soft_maps_do_not_accumulate():
    """A faint "achieved" everywhere: the soft join sums it along paths, the critics' max join does not;
    a blocked move worth 0 does not let a faint passable map be retried through a wall."""
    a = jnp.full((9, 9, 4), 0.004)
    p = jnp.ones((9, 9, 4))
    v_soft, _ = value_iteration(a, jnp.zeros_like(a), p, 0.99, 50)
    v_max, _ = value_iteration(a, jnp.zeros_like(a), p, 0.99, 50, combine="max", blocked="zero")
    assert float(v_soft.min()) > 0.1 and float(v_max.max()) <= 0.004 + 1e-7
    a = jnp.zeros((9, 9, 4)).at[6, 4, :].set(1.0)  # a goal behind a faint wall at x = 5
    p = jnp.ones((9, 9, 4)).at[4, :, 0].set(0.01).at[0, :, 2].set(0.0)  # (and no way round the wrap)
    v_stay, _ = value_iteration(a, jnp.zeros_like(a), p, 0.99, 50)
    v_zero, _ = value_iteration(a, jnp.zeros_like(a), p, 0.99, 50, combine="max", blocked="zero")
    assert float(v_stay[4, 4, 0]) > 0.3 and float(v_zero[4, 4, 0]) < 0.02
    with pytest.raises(ValueError, match="blocked"):
        value_iteration(a, a, p, 0.99, 1, blocked="bounce")


def test_pad_blank_and_pose():
    s = ENV.reset(jax.random.PRNGKey(0))
    img = skill_obs(s).image
    assert agent_pose(img) == tuple(int(t) for t in (s.agent_pos[0], s.agent_pos[1], s.agent_dir))
    assert int(blank_agent(img)[s.agent_pos[0], s.agent_pos[1], 0]) == C.EMPTY
    small = M.make("KeyCorridorGoal-S3R3").reset(jax.random.PRNGKey(0)).grid
    big = pad_grid(small, 25)
    assert big.shape == (25, 25, 3) and np.array_equal(big[:7, :7], small) and (big[7:, :, 0] == C.WALL).all()
    with pytest.raises(ValueError, match="does not fit"):
        pad_grid(big, 7)


def test_learned_policy_gates_and_branches():
    net = SkillNet(goto_ids(LIB))
    pol = LearnedPolicy(LIB, net, net.init(jax.random.PRNGKey(0)))
    assert pol.gated == tuple(sk.kind != "goto" for sk in LIB)
    s = ENV.reset(jax.random.PRNGKey(2))
    for i in (0, 11):  # a concrete id traces one branch; a traced id both: same execution
        a = execute(ENV, s, i, pol, LIB)
        b = jax.jit(lambda o: execute(ENV, s, o, pol, LIB))(jnp.int32(i))
        assert int(a.steps) == int(b.steps) and bool(a.success) == bool(b.success)
    # the given skills are the oracle's, so the held-out measurement runs only the learned ones
    # (`skill_metrics.own_skills`) and reads the given ones off the oracle's executions
    from experiments.skill_metrics import own_skills

    assert own_skills(pol, LIB) == net.skills and own_skills(OraclePolicy(LIB), LIB) == tuple(range(len(LIB)))
    states = filled(StartSampler(("KeyCorridorGoal-S3R3",), walkers=8, pool_size=32, size=7),
                    jax.random.PRNGKey(4)).pool
    given = (5, 8, 11, 12)  # one given skill of each kind (pickup, drop, open, unlock)
    assert not set(given) & set(net.skills)
    mine = jax.jit(lambda st: skill_returns(st, pol, LIB, 0.99, skills=given))(states)
    theirs = jax.jit(lambda st: skill_returns(st, OraclePolicy(LIB), LIB, 0.99, skills=given))(states)
    for a, o in zip(mine, theirs, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(o))
    assert np.asarray(theirs[2]).any()  # some given skill succeeds from these states: not a vacuous match


@pytest.mark.slow  # CI runs the grouped path end to end (the train_skills smoke); ~80 s
def test_grouped_executions_equal_per_skill_ones():
    """`skill_returns` runs a policy's groups of skills (`skill_groups`) as one vmapped program with a traced
    id: the same returns, steps, success and final poses as one program per skill with a concrete id."""
    states = filled(StartSampler(("KeyCorridorGoal-S3R3",), walkers=8, pool_size=32, size=7),
                    jax.random.PRNGKey(5)).pool
    net = SkillNet(goto_ids(LIB))
    pol = LearnedPolicy(LIB, net, net.init(jax.random.PRNGKey(1)))
    for policy, ids in ((OraclePolicy(LIB), None), (pol, (net.skills[1], 5, 9, 12))):
        runs = [jax.jit(lambda st, g=g: skill_returns(st, policy, LIB, 0.99, poses=True, skills=ids, grouped=g))(states)
                for g in (True, False)]
        for a, b in zip(*runs, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        assert np.asarray(runs[0][2]).any() and not np.asarray(runs[0][2]).all()  # not a vacuous match
    assert [g for g, _ in pol.groups()] == [(i,) for i in net.skills] + [
        tuple(i for i in range(len(LIB)) if i not in net.skills)]

    class Partial:  # a policy whose groups leave a skill out
        gated = OraclePolicy(LIB).gated
        groups = lambda self: [((0, 1), OraclePolicy(LIB))]

    from vfs_jax.rl.policy_eval import skill_groups

    with pytest.raises(ValueError, match=r"omit skill ids \[2\]"):
        skill_groups(Partial(), (0, 1, 2))


def test_trace_matches_the_execution():
    s = ENV.reset(jax.random.PRNGKey(3))
    for i in range(len(LIB)):
        plain = execute(ENV, s, i, OraclePolicy(LIB), LIB, "scan")
        res, rec = execute(ENV, s, i, OraclePolicy(LIB), LIB, "scan", trace=True)
        assert int(res.steps) == int(plain.steps) == int(rec["alive"].sum())
        assert bool(rec["success"][int(res.steps) - 1]) == bool(plain.success)
    with pytest.raises(ValueError, match="trace=True needs mode='scan'"):
        execute(ENV, s, 0, OraclePolicy(LIB), LIB, "while", trace=True)


def test_start_states_cover_tasks_and_mid_task_situations():
    sampler = StartSampler(("KeyCorridor-S3R3", "KeyCorridorGoal-S3R3"), walkers=16, pool_size=16 * 2 * 4, size=9)
    st = filled(sampler, jax.random.PRNGKey(0))
    task = np.asarray(st.pool_task)
    assert np.bincount(task).tolist() == [64, 64]
    g = np.asarray(st.pool.grid)
    assert g.shape == (128, 9, 9, 3)
    assert ((g[task == 0][..., 0] == C.BALL).any((1, 2))).all() and ((g[task == 1][..., 0] == C.GOAL).any((1, 2))).all()
    assert (g[:, 7:, :, 0] == C.WALL).all() and (g[:, :, 7:, 0] == C.WALL).all()  # 7x7, padded with walls
    opened = ((g[..., 0] == C.DOOR) & (g[..., 2] == C.OPEN)).any((1, 2)).mean()
    assert opened > 0.1  # doors opened along the walks: mid-task states, not only fresh layouts
    held_out = filled(sampler, jax.random.PRNGKey(1)).pool
    assert not np.array_equal(np.asarray(held_out.grid), g)


@pytest.mark.parametrize("bad, match", [(dict(tasks=("Nope",)), "unknown maze"), (dict(walkers=0), "walkers"),
                                        (dict(pool_size=100), "multiple"), (dict(eps=2.0), "eps"),
                                        (dict(size=10), "size must be >= 25")])
def test_start_sampler_rejects_bad_config(bad, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(StartSampler(TASKS, walkers=8, pool_size=64), **bad)


def test_skillnet_rejects_bad_config():
    with pytest.raises(ValueError, match="SkillNet.skills"):
        SkillNet(())
    with pytest.raises(ValueError, match="SkillNet.tau"):
        SkillNet((0,), tau=0)


@pytest.mark.slow  # CI: test_batch_execution_equals_vmapped_executions checks the DDQN's execution path
def test_chunked_goto_maps_give_the_same_executions():
    """`LearnedPolicy.chunk`: the GoTo maps of a vmapped batch computed a few states at a time give the
    same executions (steps, success, final state) as one wide vmap."""
    net = SkillNet(goto_ids(LIB))
    params = jax.tree.map(lambda x: x * 3.0, net.init(jax.random.PRNGKey(3)))
    states = ENV.reset_batch(jax.random.PRNGKey(6), 12)
    ids = jnp.asarray([net.skills[i % net.n] if i % 3 else 9 for i in range(12)], jnp.int32)  # GoTo and a given one

    def run(chunk):
        pol = LearnedPolicy(LIB, net, params, chunk)
        return jax.jit(jax.vmap(lambda s, o: execute(ENV, s, o, pol, LIB)))(states, ids)

    plain = run(0)
    assert len(set(np.asarray(plain.steps).tolist())) > 2  # executions that differ: not a vacuous match
    for chunk in (5, 16):
        for a, b in zip(jax.tree.leaves(run(chunk)), jax.tree.leaves(plain), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert LearnedPolicy(LIB, net, params, 5) != LearnedPolicy(LIB, net, params, 0)  # a static field of the jit key


def test_fast_goto_maps_equal_the_module_path():
    """`SkillNet.maps(fast=True)` (the executor's `begin`: tabled body, two output columns) gives the
    training path's logits up to float rounding, and the same greedy move at every pose of these states."""
    net = SkillNet(goto_ids(LIB))
    params = jax.tree.map(lambda x: x * 3.0, net.init(jax.random.PRNGKey(4)))
    obs = skill_obs(ENV.reset_batch(jax.random.PRNGKey(8), 4))
    for i in range(4):
        for slot in (0, 3):
            a = net.maps(params, obs.image[i], obs.carrying[i], slot)["logits"]
            b = net.maps(params, obs.image[i], obs.carrying[i], slot, fast=True)["logits"]
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-4, atol=1e-3)
            gap = np.sort(np.asarray(a), -1)
            clear = gap[..., -1] - gap[..., -2] > 1.0  # poses without a near-tie (beta * log: 1.0 is ~1% in Q)
            assert clear.mean() > 0.2
            np.testing.assert_array_equal(np.asarray(a).argmax(-1)[clear], np.asarray(b).argmax(-1)[clear])


def test_batch_execution_equals_vmapped_executions(task="KeyCorridorGoal-S3R3"):
    """`execute_batch` (the learned GoTo maps only where a learned skill runs, `LearnedPolicy.compact`) equals
    `execute` vmapped over the batch, field by field, for compaction off and on, under an outer vmap (the
    DDQN's runs) too, with given, learned, disallowed and out-of-range skills in the batch."""
    from vfs_jax.skills.executor import execute_batch

    n = 16
    env = M.make(task)
    states = filled(StartSampler((task,), walkers=8, pool_size=n, size=env.width), jax.random.PRNGKey(6)).pool
    net = SkillNet(goto_ids(LIB))
    params = net.init(jax.random.PRNGKey(2))
    skills = jax.random.randint(jax.random.PRNGKey(3), (n,), -1, len(LIB) + 1)
    allowed = jax.random.uniform(jax.random.PRNGKey(4), (n,)) > 0.15
    ref_pol = LearnedPolicy(LIB, net, params, compact=0)
    want = jax.jit(jax.vmap(lambda s, o, ok: execute(env, s, o, ref_pol, LIB, allowed=ok)))(states, skills, allowed)
    learned_ran = np.asarray(want.ran) & np.isin(np.asarray(skills), net.skills)
    assert learned_ran.any() and (np.asarray(want.ran) & ~learned_ran).any() and not np.asarray(want.ran).all()
    for compact in (0, 5, 8):
        pol = LearnedPolicy(LIB, net, params, compact=compact)
        got = jax.jit(lambda s, o, ok, pol=pol: execute_batch(env, s, o, pol, LIB, ok))(states, skills, allowed)
        chex.assert_trees_all_equal(got, want)
    pol = LearnedPolicy(LIB, net, params, compact=5)
    two = lambda t: jax.tree.map(lambda x: x.reshape((2, n // 2) + x.shape[1:]), t)
    got = jax.jit(jax.vmap(lambda s, o, ok: execute_batch(env, s, o, pol, LIB, ok)))(*two((states, skills, allowed)))
    chex.assert_trees_all_equal(got, two(want))
    with pytest.raises(ValueError, match="execute_batch: mode"):
        execute_batch(env, states, skills, pol, LIB, mode="for")
