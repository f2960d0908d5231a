"""Learned critics: an Embed over observations that can fit the exact values of a state set."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from vfs_jax.repr.critics import PASSABLE, LearnedCritics, classify, thresholds
from vfs_jax.rl.policy_eval import exact_labels, skill_returns
from vfs_jax.skills import OraclePolicy, default_library
from vfs_jax.skills.library import GAMMA
from vfs_jax.skills.oracle import exact_values
from vfs_jax.skills.starts import StartSampler, filled
from vfs_jax.vfs import skill_obs, vfs

LIB = default_library()


def _states(n=32, seed=0):
    sampler = StartSampler(("KeyCorridorGoal-S3R3",), walkers=8, pool_size=32, size=7)
    return jax.tree.map(lambda x: x[:n], filled(sampler, jax.random.PRNGKey(seed)).pool)


def test_thresholds_separate_the_exact_classes():
    lo, hi = thresholds(0.99, 50)
    assert 0 < lo < 0.99 ** 50 < 0.99 < hi < 1
    v = jnp.array([1.0, 0.99, 0.99 ** 50, 0.0])
    assert classify(v, lo, hi).tolist() == [2, 1, 1, 0]
    s = _states(8)
    labels = np.asarray(exact_labels(s, LIB))
    exact = np.asarray(jax.vmap(lambda x: exact_values(x, LIB))(s))
    assert np.array_equal(np.asarray(classify(jnp.asarray(exact), lo, hi)), labels)


def test_oracle_returns_are_the_exact_values():
    s = _states(16)
    ret, steps, _ = skill_returns(s, OraclePolicy(LIB), LIB, 0.99)
    exact = jax.vmap(lambda x: exact_values(x, LIB))(s)
    np.testing.assert_allclose(np.asarray(ret), np.asarray(exact), atol=1e-6)
    some, some_steps, _ = skill_returns(s, OraclePolicy(LIB), LIB, 0.99, skills=(7, 2))  # a subset, in its order
    np.testing.assert_array_equal(np.asarray(some), np.asarray(ret)[:, [7, 2]])
    np.testing.assert_array_equal(np.asarray(some_steps), np.asarray(steps)[:, [7, 2]])


def test_embed_interface_and_leading_dims():
    c = LearnedCritics(LIB)
    params = c.init(jax.random.PRNGKey(0))
    obs = skill_obs(_states(8))
    z = vfs(c, obs, params)
    assert z.shape == (8, len(LIB)) and bool(jnp.all((z >= 0) & (z <= 1)))
    two = jax.tree.map(lambda x: x.reshape((2, 4) + x.shape[1:]), obs)
    np.testing.assert_allclose(np.asarray(vfs(c, two, params)).reshape(8, -1), np.asarray(z), atol=1e-6)
    assert c.rounds.tolist() == [49 if s.kind == "drop" or s.name == "GoTo(goal)" else 50 if s.navigates else 0
                                 for s in LIB]


def test_critics_fit_the_exact_values_of_a_fixed_state_set():
    c = LearnedCritics(LIB, tol=None)  # the early stop (a while_loop) has no reverse-mode gradient
    states = _states(16)
    obs = skill_obs(states)
    target = jax.vmap(lambda x: exact_values(x, LIB))(states)
    params = c.init(jax.random.PRNGKey(1))
    tx = optax.adam(3e-3)
    opt = tx.init(params)

    def loss(p):
        return 0.5 * ((c(p, obs) - target) ** 2).mean()

    @jax.jit
    def steps(params, opt):
        def one(carry, _):
            p, o = carry
            g = jax.grad(loss)(p)
            u, o = tx.update(g, o, p)
            return (optax.apply_updates(p, u), o), None
        return jax.lax.scan(one, (params, opt), None, length=100)[0]

    before = float(jnp.abs(c(params, obs) - target).mean())
    for _ in range(3):
        params, opt = steps(params, opt)
    after = float(jnp.abs(c(params, obs) - target).mean())
    assert after < 0.05 and after < before / 4, (before, after)
    # Z(s) with the early stop (the default) equals the full tau rounds to well within the critics' error
    z_stop = LearnedCritics(LIB)(params, obs)
    np.testing.assert_allclose(np.asarray(z_stop), np.asarray(c(params, obs)), atol=2e-3)


def test_fit_thresholds_splits_adjacent_classes_and_keeps_defaults():
    from vfs_jax.repr.critics import fit_thresholds

    rng = np.random.default_rng(0)
    lab = rng.integers(0, 3, (400, 3))
    lab[:, 1] = 0  # a skill that never runs (a box skill): its defaults stay
    lab[:, 2] = np.where(lab[:, 2] == 1, 2, lab[:, 2])  # never runnable (Drop(ball)): achieved or not runnable
    v = np.where(lab == 2, 0.999, np.where(lab == 1, 0.9, 0.02)) + rng.normal(0, 0.003, lab.shape)
    v[:, 2] = np.where(lab[:, 2] == 2, 0.992, v[:, 2])  # achieved read just under the default hi (0.995)
    lo, hi = fit_thresholds(v, lab, (0.3, 0.995))
    assert 0.03 < lo[0] < 0.89 and 0.91 < hi[0] < 0.99  # between the clusters, not at the defaults
    assert np.asarray(classify(jnp.asarray(v[:, 0]), lo[0], hi[0])).tolist() == lab[:, 0].tolist()
    assert (lo[1], hi[1]) == (np.float32(0.3), np.float32(0.995))
    # one cut between not runnable and achieved, so "runnable" is never read: every label right
    assert lo[2] == hi[2] and 0.03 < hi[2] < 0.99
    assert np.asarray(classify(jnp.asarray(v[:, 2]), lo[2], hi[2])).tolist() == lab[:, 2].tolist()
    assert (np.asarray(classify(jnp.asarray(v[:, 2]), 0.3, 0.995)) == 1).any()  # the defaults misread them


def test_values_at_the_agent_equal_the_value_maps():
    """Z(s) from one forward reachability map of the agent (`at_agent`, what the embed computes) equals
    every head's backward value map read at the agent, with and without the early stop."""
    import dataclasses

    from vfs_jax.nets import agent_pose

    c = LearnedCritics(LIB)
    params = jax.tree.map(lambda x: x * 3.0, c.init(jax.random.PRNGKey(2)))  # sharper, varied maps
    obs = skill_obs(_states(8, seed=1))

    def back(o):
        x, y, d = agent_pose(o.image)
        return c.value_maps(params, o)[x, y, d]

    ref = jax.vmap(back)(obs)
    for tol in (None, 1e-5):
        got = jax.vmap(lambda o, t=tol: dataclasses.replace(c, tol=t).at_agent(params, o))(obs)
        np.testing.assert_allclose(np.asarray(got), np.asarray(ref), atol=1e-4)
    assert float(ref.std()) > 1e-3  # the check is not between two constant outputs
    c_any = dataclasses.replace(c, achieved="any")  # the older reading, same check
    ref = jax.vmap(lambda o: c_any.value_maps(params, o)[agent_pose(o.image)])(obs)
    np.testing.assert_allclose(np.asarray(jax.vmap(lambda o: c_any.at_agent(params, o))(obs)), np.asarray(ref),
                               atol=1e-4)


def test_a_drop_is_never_achieved_by_walking():
    """Hand case: Drop(key)'s goal (facing a key, hands empty) holds one turn away but not where the agent
    stands, and it can launch nowhere. Its value is 0 (the oracle's reading: a Drop ends by dropping, and
    it carries the key while it walks), while GoTo(key) with the same maps is gamma ** 1. `achieved="any"`
    reads gamma for both."""
    from vfs_jax.nets import agent_pose

    class Fixed(LearnedCritics):
        def logits(self, params, obs):  # the maps themselves are the params
            return params

    obs = skill_obs(_states(1, seed=3))
    obs = jax.tree.map(lambda x: x[0], obs)
    x, y, d = (int(v) for v in agent_pose(obs.image))
    w, h = obs.image.shape[:2]
    names = [s.name for s in LIB]
    drop, goto = names.index("Drop(key)"), names.index("GoTo(key)")
    logit = jnp.full((w, h, 4, len(LIB), 3), -30.0).at[..., 2].set(30.0)  # nothing achieved or launched
    logit = logit.at[x, y, (d - 1) % 4, jnp.array([drop, goto]), 0].set(30.0)  # achieved one left turn away
    for achieved, want_drop in (("start", 0.0), ("any", GAMMA)):
        c = Fixed(LIB, achieved=achieved, passable="given")
        for v in (c.at_agent(logit, obs, tol=None), c.value_maps(logit, obs)[x, y, d]):
            np.testing.assert_allclose(float(v[drop]), want_drop, atol=1e-6)
            np.testing.assert_allclose(float(v[goto]), GAMMA, atol=1e-6)


def test_end_poses_face_the_skills_targets():
    """The map loss labels a successful walk's end pose: facing the key for GoTo(key), facing the goal
    (one step back from standing on it) for GoTo(goal), facing the dropped key for Drop(key)."""
    from envs.maze import constants as C
    from vfs_jax.rl.policy_eval import end_poses

    sampler = StartSampler(("KeyCorridorGoal-S3R3",), walkers=8, pool_size=128, size=7)  # has a goal square
    s = filled(sampler, jax.random.PRNGKey(4)).pool
    ret, _, succ, final = skill_returns(s, OraclePolicy(LIB), LIB, 0.99, poses=True)
    fx, fy = (np.asarray(t) for t in end_poses(final, LIB))
    final, succ, ret = np.asarray(final), np.asarray(succ), np.asarray(ret)
    grid = np.asarray(s.grid)
    names = [sk.name for sk in LIB]
    checked = {}
    for name, obj in (("GoTo(key)", C.KEY), ("GoTo(goal)", C.GOAL), ("GoTo(door)", C.DOOR)):
        j = names.index(name)
        for i in np.flatnonzero(succ[:, j] & (ret[:, j] < 1)):
            dx, dy = C.DIR_TO_VEC[final[i, j, 2]]
            assert grid[i, fx[i, j] + dx, fy[i, j] + dy, 0] == obj, (name, i)
            checked[name] = checked.get(name, 0) + 1
    assert checked.get("GoTo(goal)", 0) >= 1 and sum(checked.values()) >= 10, checked


def test_conv3x3_equals_flax_conv():
    """`nets.Conv3x3` (shifted matrix products, fast gradients inside lax.scan on XLA:CPU) has nn.Conv's
    parameters and outputs, stride 1 and 2, odd and even sizes."""
    import flax.linen as nn

    from vfs_jax.nets import Conv3x3

    for shape, stride in (((3, 25, 25, 5), 1), ((2, 64, 64, 4), 2), ((2, 7, 7, 3), 2), ((4, 6, 5, 2), 1)):
        x = jax.random.normal(jax.random.PRNGKey(1), shape)
        ref, mine = nn.Conv(6, (3, 3), strides=stride, padding="SAME"), Conv3x3(6, strides=stride)
        p = ref.init(jax.random.PRNGKey(0), x)
        chex.assert_trees_all_equal_shapes(p, mine.init(jax.random.PRNGKey(0), x))
        chex.assert_trees_all_close(mine.apply(p, x), ref.apply(p, x), atol=1e-5)


def test_given_passable_is_the_walking_rule_of_the_faced_cell():
    """`passable="given"`: at every pose, 1 exactly where the oracle's walking rule lets a forward move
    through the faced cell (the agent's own cell read as empty); both readings of V agree with it."""
    import dataclasses

    import pytest

    from envs.maze import constants as C
    from envs.maze.grid import front_cells
    from vfs_jax.nets import agent_pose
    from vfs_jax.repr.critics import given_passable
    from vfs_jax.skills.oracle import nav_passable

    s = _states(6, seed=3)
    obs = skill_obs(s)
    got = np.asarray(jax.vmap(given_passable)(obs.image))
    grid = s.grid.at[jnp.arange(6), s.agent_pos[:, 0], s.agent_pos[:, 1]].set(jnp.array([C.EMPTY, 0, 0], s.grid.dtype))
    want = np.asarray(jax.vmap(lambda g: nav_passable(front_cells(g)))(grid)).astype(np.float32)
    inside = np.zeros(got.shape[1:3], bool)
    inside[1:-1, 1:-1] = True  # the border poses face outside (`roll` wraps there; walls never move)
    np.testing.assert_array_equal(got[:, inside], want[:, inside])
    assert 0 < got[:, inside].mean() < 1
    c = LearnedCritics(LIB, passable="given")
    params = jax.tree.map(lambda x: x * 3.0, c.init(jax.random.PRNGKey(2)))
    back = jax.vmap(lambda o: c.value_maps(params, o)[agent_pose(o.image)])(obs)
    fwd = jax.vmap(lambda o: dataclasses.replace(c, tol=None).at_agent(params, o))(obs)
    np.testing.assert_allclose(np.asarray(fwd), np.asarray(back), atol=1e-4)
    with pytest.raises(ValueError, match="LearnedCritics.passable"):
        LearnedCritics(LIB, passable="sometimes")


def test_reach_maps_give_the_values_and_the_negative_loss_reads_only_zero_returns():
    """V at the agent is max over poses of reach_maps * max(achieved, gamma * launch) (what `at_agent`
    computes); the negative loss only counts the (state, skill) pairs whose return is 0, where reachable."""
    import optax

    from vfs_jax.nets import agent_pose
    from vfs_jax.rl.policy_eval import CriticTrainer

    params = jax.tree.map(lambda x: x * 3.0, LearnedCritics(LIB).init(jax.random.PRNGKey(2)))
    obs = skill_obs(_states(4, seed=1))
    for achieved in ("any", "start"):
        c = LearnedCritics(LIB, achieved=achieved)
        d = jax.vmap(lambda o: c.reach_maps(params, o))(obs)
        sig = jax.nn.sigmoid(jax.vmap(lambda o: c.logits(params, o))(obs))
        start = jnp.asarray(c.start_only)  # "start": Drop / Pickup / Open / Unlock count achieved where they stand
        goal = jnp.maximum(jnp.where(start, 0.0, sig[..., 0]), c.gamma * sig[..., 1])
        here = jax.vmap(lambda s, o: s[agent_pose(o.image)][..., 0])(sig, obs)  # [n, k] achieved at the agent
        walk = (d * goal).max(axis=(1, 2, 3))
        want = jax.vmap(lambda o: c.at_agent(params, o, tol=None))(obs)
        np.testing.assert_allclose(np.asarray(jnp.where(start, jnp.maximum(here, walk), walk)), np.asarray(want),
                                   atol=1e-5)
        assert c.start_only.any() == (achieved == "start")
    logit = jnp.zeros((1, 2, 2, 4, 2, 3))
    w = jnp.zeros((1, 2, 2, 4, 2)).at[0, 0, 0, 0, :].set(1.0)  # one reachable pose per head
    fin = np.array([False, True])  # head 0 ends on arrival (achieved counts), head 1 on an action (launch)
    bce0 = float(optax.sigmoid_binary_cross_entropy(jnp.float32(0), jnp.float32(0)))
    loss = CriticTrainer.negative_loss(logit, w, jnp.array([[0.0, 0.9]]), fin)  # head 1 succeeded: not counted
    np.testing.assert_allclose(float(loss), bce0, rtol=1e-6)  # one channel of head 0 at its one pose
    logit = logit.at[0, 0, 0, 0, 0, 1].set(50.0)  # head 0's launch logit: not its channel, so no change
    np.testing.assert_allclose(float(CriticTrainer.negative_loss(logit, w, jnp.array([[0.0, 0.9]]), fin)), bce0,
                               rtol=1e-6)
    assert float(CriticTrainer.negative_loss(logit, w, jnp.array([[0.5, 0.9]]), fin)) == 0.0
    # per-skill means: head 0 fails at 3 poses with BCE b0 each, head 1 at 1 pose with BCE b1
    logit = jnp.zeros((1, 2, 2, 4, 2, 3)).at[0, 0, 0, 0, 1, 1].set(2.0)  # head 1's launch at its one pose
    w = jnp.zeros((1, 2, 2, 4, 2)).at[0, 0, 0, :3, 0].set(1.0).at[0, 0, 0, 0, 1].set(1.0)
    b1 = float(optax.sigmoid_binary_cross_entropy(jnp.float32(2.0), jnp.float32(0)))
    both = jnp.array([[0.0, 0.0]])
    np.testing.assert_allclose(float(CriticTrainer.negative_loss(logit, w, both, fin)), (3 * bce0 + b1) / 4, rtol=1e-6)
    np.testing.assert_allclose(float(CriticTrainer.negative_loss(logit, w, both, fin, per_skill=True)),
                               (bce0 + b1) / 2, rtol=1e-6)
    np.testing.assert_allclose(float(CriticTrainer.negative_loss(logit, w, jnp.array([[0.0, 0.5]]), fin, True)),
                               bce0, rtol=1e-6)  # head 1 succeeded: the mean is over head 0 alone


def test_colour_match_bit_marks_the_cells_of_the_carried_colour():
    """With the match embedding (0 for "no match", v for "match"), nothing carried gives the logits of a
    critic without the bit; carrying a key changes only poses near a cell of the key's colour."""
    import dataclasses

    from envs.maze import constants as C

    s = jax.tree.map(lambda x: x[0], _states(1, seed=4))
    plain, match = LearnedCritics(LIB, colour_match=False), LearnedCritics(LIB, colour_match=True)
    p = match.init(jax.random.PRNGKey(0))["params"]
    assert "match" in p and "match" not in plain.init(jax.random.PRNGKey(0))["params"]
    p = {**p, "match": {"embedding": jnp.zeros((2, match.features)).at[1].set(1.0)}}
    base = {k: v for k, v in p.items() if k != "match"}
    obs = skill_obs(s)
    empty = dataclasses.replace(obs, carrying=jnp.zeros(2, jnp.uint8))
    np.testing.assert_allclose(np.asarray(match.logits({"params": p}, empty)),
                               np.asarray(plain.logits({"params": base}, empty)), atol=1e-6)
    col = int(np.asarray(obs.image)[..., 1][np.asarray(obs.image)[..., 0] == C.DOOR][0])
    key = dataclasses.replace(obs, carrying=jnp.array([C.KEY, col], jnp.uint8))
    diff = np.abs(np.asarray(match.logits({"params": p}, key)) - np.asarray(plain.logits({"params": base}, key)))
    same = np.asarray(obs.image)[..., 1] == col
    near = np.zeros_like(same)  # cells within one step of a cell of that colour (the conv's reach, and the front)
    for dx in (-2, -1, 0, 1, 2):
        for dy in (-2, -1, 0, 1, 2):
            near |= np.roll(same, (dx, dy), axis=(0, 1))
    assert diff.max() > 1e-3 and diff[~near].max() < 1e-6


@pytest.mark.slow  # `per_skill` is an ablation option; ~55 s
def test_per_skill_critics_are_independent_networks():
    """`per_skill=True`: one PoseMaps per skill, stacked; head j's value depends on slice j of the params
    only, and the values have the shared critics' shape."""
    c = LearnedCritics(LIB, passable="given", per_skill=True, tol=None)
    params = jax.tree.map(lambda x: x * 3.0, c.init(jax.random.PRNGKey(1)))
    k = len(LIB)
    chex.assert_tree_shape_prefix(params["params"]["heads"], (k,))
    obs = skill_obs(_states(2, seed=5))
    chex.assert_shape(c(params, obs), (2, k))
    j = 0  # GoTo(door): a walking head
    g = jax.grad(lambda p: c(p, obs)[:, j].sum())(params)
    norms = np.asarray(sum(jnp.abs(x).reshape(k, -1).sum(1) for x in jax.tree.leaves(g["params"]["heads"])))
    assert norms[j] > 0 and np.all(norms[np.arange(k) != j] == 0)
    with pytest.raises(ValueError, match="per_skill needs passable='given'"):
        LearnedCritics(LIB, per_skill=True)


@pytest.mark.slow  # CI: test_fast_z_equals_the_full_output_layer checks Z's fast path; ~70 s
def test_chunked_z_equals_one_wide_vmap():
    """Z(s) of a batch in chunks (`vfs_jax.chunks`, the CPU default) is the one-vmap value bit for bit, as a
    batch call and under an outer vmap; with `tol=None` (differentiable) there is no chunking."""
    c = LearnedCritics(LIB)
    params = jax.tree.map(lambda x: x * 3.0, c.init(jax.random.PRNGKey(2)))
    obs = skill_obs(_states(32, seed=3))
    plain = np.asarray(jax.jit(lambda o: c(params, o, 0))(obs))
    assert plain.std() > 0.01  # values that differ between states: not a vacuous match
    for size in (5, 16):
        np.testing.assert_array_equal(np.asarray(jax.jit(lambda o, s=size: c(params, o, s))(obs)), plain)
        np.testing.assert_array_equal(np.asarray(jax.jit(jax.vmap(lambda o, s=size: c(params, o, s)))(obs)), plain)
    g = jax.grad(lambda p: LearnedCritics(LIB, tol=None)(p, obs).sum())(params)  # grad still goes through
    assert any(float(jnp.abs(x).sum()) > 0 for x in jax.tree.leaves(g))


@pytest.mark.parametrize("kind", ["critic", "goto", "deep"])
def test_tabled_pose_hidden_equals_the_module(kind):
    """`nets.pose_hidden` + `pose_out` (lookup tables over cell codes, then only the asked columns) give
    `PoseMaps`' logits up to float rounding: a critic (13 heads, shared passable, colour match), the GoTo
    body (conditioned on a skill id) and a deeper per-pose MLP."""
    from vfs_jax.nets import PoseMaps, blank_agent, pose_hidden, pose_out

    mod = {"critic": PoseMaps(n_heads=13, shared_passable=True, colour_match=True),
           "goto": PoseMaps(n_heads=1, n_cond=5), "deep": PoseMaps(n_heads=2, depth=2, colour_match=True)}[kind]
    states = _states(8, seed=4)
    obs = skill_obs(states)
    skill = jnp.int32(3) if mod.n_cond else None
    params = mod.init(jax.random.PRNGKey(0), obs.image[0], obs.carrying[0], skill)
    params = jax.tree.map(lambda x: x * 2.0, params)  # away from the init's small values
    for i in range(8):
        img, car = blank_agent(obs.image[i]), obs.carrying[i]
        want = mod.apply(params, img, car, skill)
        flat = want.reshape(want.shape[:3] + (-1,))
        cols = np.arange(2 * mod.n_heads + 1 if mod.shared_passable else 3 * mod.n_heads)
        got = pose_out(params, pose_hidden(mod, params, img, car, skill), cols)
        ref = flat if not mod.shared_passable else jnp.concatenate(
            [want[..., :2].reshape(want.shape[:3] + (-1,)), want[..., :1, 2]], axis=-1)
        np.testing.assert_allclose(np.asarray(got), np.asarray(ref), rtol=1e-5, atol=1e-4)
        assert float(jnp.abs(ref).max()) > 1.0  # logits that vary: not a vacuous match
    sub = pose_out(params, pose_hidden(mod, params, img, car, skill), [1, 0])  # any subset, any order
    np.testing.assert_allclose(np.asarray(sub), np.asarray(ref[..., [1, 0]]), rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("passable", PASSABLE)
def test_fast_z_equals_the_full_output_layer(passable):
    """`__call__` (`at_agent(fast=True)`: tabled body, 13 of 27 output columns per pose, the standing heads
    read at the agent's pose only) gives the full path's Z(s) on start states of every task, and the same
    three-way reading, with the learned and the given passable map."""
    c = LearnedCritics(LIB, passable=passable)
    params = jax.tree.map(lambda x: x * 3.0, c.init(jax.random.PRNGKey(5)))
    sampler = StartSampler(("KeyCorridorGoal-S3R3", "MultiRoom-N4-S5"), walkers=8, pool_size=32, size=25)
    obs = skill_obs(filled(sampler, jax.random.PRNGKey(6)).pool)
    full = jax.jit(jax.vmap(lambda o: c.at_agent(params, o)))(obs)
    fast = jax.jit(lambda o: c(params, o))(obs)
    np.testing.assert_allclose(np.asarray(fast), np.asarray(full), atol=1e-5)
    assert float(full.std()) > 0.01
    lo, hi = c.thresholds
    np.testing.assert_array_equal(np.asarray(classify(fast, lo, hi)), np.asarray(classify(full, lo, hi)))
