"""Double DQN: the target on a hand example, truncation vs termination, a chain SMDP, vmapped seeds,
determinism, the NaN guard and the config checks."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from vfs_jax.repr import OracleCritics
from vfs_jax.rl import noop, replay
from vfs_jax.rl.ddqn import DDQNConfig, Trainer, ddqn_targets, hparams, n_step_batch
from vfs_jax.run import Run
from vfs_jax.skills import OraclePolicy, Skill, default_library

LIB = default_library()
TINY = DDQNConfig(n_envs=8, iters_per_chunk=6, buffer_size=256, batch_size=16, learning_starts=16, hidden=(32, 32, 32))


def test_double_dqn_target_hand_example():
    q_online = jnp.array([[1.0, 3.0, 2.0]])  # online net picks action 1
    q_target = jnp.array([[10.0, 4.0, 20.0]])  # the target net values action 1 at 4 (not its own max, 20)
    y = ddqn_targets(q_online, q_target, jnp.array([0.5]), jnp.array([0.9]), jnp.array([False]))
    np.testing.assert_allclose(y, [0.5 + 0.9 * 4.0])
    y = ddqn_targets(q_online, q_target, jnp.array([0.5]), jnp.array([0.9]), jnp.array([True]))
    np.testing.assert_allclose(y, [0.5])  # no bootstrap through termination
    y = ddqn_targets(q_online, q_target, jnp.array([0.0]), jnp.array([0.9]), jnp.array([False]),
                     mask=jnp.array([[True, False, True]]))
    np.testing.assert_allclose(y, [0.9 * 20.0])  # masked: action 2 is the online argmax


@pytest.mark.slow  # `q_heads` is a probe-only ablation; ~60 s
def test_clipped_double_q_loss_by_hand():
    """`q_heads` = 2: the target is the min over the target net's heads at the argmax of the online heads' mean,
    and each head regresses on it (TD part alone: no gate, no no-op targets)."""
    tr = _chain_trainer(q_heads=2)
    hp = hparams(gamma=0.9)
    online = tr.init(jax.random.PRNGKey(0), hp).params
    target = tr.init(jax.random.PRNGKey(1), hp).params
    eye = jnp.eye(5, dtype=jnp.float32)
    batch = {"z": eye[:3], "a": jnp.array([0, 1, 1]), "r": jnp.array([0.0, 1.0, 0.0]), "z2": eye[1:4],
             "term": jnp.array([False, True, False]), "trunc": jnp.zeros(3, bool), "k": jnp.ones(3, jnp.int32)}
    qo, qt = (np.asarray(tr.qnet.apply(p, eye, True)) for p in (online, target))  # [5, heads, actions]
    assert qo.shape == (5, 2, 2) and not np.allclose(qo[:, 0], qo[:, 1])  # two different heads
    np.testing.assert_allclose(tr.q_values(online, eye), qo.mean(1), rtol=1e-6)
    want = 0.0
    for i in range(3):
        s, a, s2 = i, int(batch["a"][i]), i + 1
        a_star = qo[s2].mean(0).argmax()
        y = float(batch["r"][i]) + (0.0 if bool(batch["term"][i]) else 0.9 * qt[s2, :, a_star].min())
        want += sum(0.5 * (qo[s, h, a] - y) ** 2 for h in range(2)) / 6
    loss, q_sa = tr.loss(online, target, batch, jnp.float32(0.9))
    np.testing.assert_allclose(loss, want, rtol=1e-5)
    np.testing.assert_allclose(q_sa, np.mean([qo[i, :, int(batch["a"][i])].mean() for i in range(3)]), rtol=1e-5)


def test_x_dropout_zeroes_the_x_part_of_z_and_z2_together_and_needs_an_x():
    """The chain's one-hot Z is 5 wide over 2 skills, so entries 2-4 play X: a dropped transition loses them in z
    and z2 alike, a kept one keeps both, and the skill values are never touched."""
    tr = _chain_trainer(x_dropout=0.5)
    z, z2 = jax.random.uniform(jax.random.PRNGKey(0), (2, 400, 5)) + 0.1
    out = tr._drop_x({"z": z, "z2": z2, "a": jnp.zeros(400, jnp.int32)}, jax.random.PRNGKey(1))
    gone = np.asarray(out["z"][:, 2:] == 0).all(1)
    np.testing.assert_array_equal(gone, np.asarray(out["z2"][:, 2:] == 0).all(1))
    assert 150 < gone.sum() < 250 and not np.asarray(out["z"][~gone, 2:] == 0).any()
    np.testing.assert_array_equal(np.asarray(out["z"][~gone]), np.asarray(z[~gone]))
    np.testing.assert_array_equal(np.asarray(out["z"][:, :2]), np.asarray(z[:, :2]))
    np.testing.assert_array_equal(np.asarray(out["z2"][:, :2]), np.asarray(z2[:, :2]))
    with pytest.raises(ValueError, match="x_dropout zeroes the X"):  # Z alone: nothing past the skill values
        Trainer(dataclasses.replace(TINY, x_dropout=0.5), M.make("MultiRoom-N2-S4"), OracleCritics(LIB),
                OraclePolicy(LIB), LIB)


def test_n_step_target_hand_example():
    """Windows of three transitions, discount 0.5 each: the rewards sum to the window's end, or to the first
    episode end, and the bootstrap starts from there."""
    f = lambda *v: jnp.asarray(v, jnp.float32)
    win = {"z": f([[0.0], [1.0], [2.0]], [[3.0], [4.0], [5.0]], [[6.0], [7.0], [8.0]]),
           "a": jnp.array([[1, 2, 3], [4, 5, 6], [7, 8, 9]]), "r": f([1, 2, 4], [1, 2, 4], [1, 2, 4]),
           "z2": f([[10.0], [11.0], [12.0]], [[13.0], [14.0], [15.0]], [[16.0], [17.0], [18.0]]),
           "term": jnp.array([[False, False, False], [False, True, False], [False, False, False]]),
           "trunc": jnp.array([[False, False, False], [False, False, False], [True, False, False]])}
    out = n_step_batch(win, jnp.full((3, 3), 0.5))
    np.testing.assert_allclose(out["r"], [1 + 0.5 * 2 + 0.25 * 4, 1 + 0.5 * 2, 1])
    np.testing.assert_allclose(out["z2"][:, 0], [12, 14, 16])  # the last transition's next Z
    assert np.asarray(out["term"]).tolist() == [False, True, False]  # truncation still bootstraps
    np.testing.assert_allclose(out["disc"], [0.125, 0.25, 0.5])
    np.testing.assert_allclose(out["z"][:, 0], [0, 3, 6])
    assert np.asarray(out["a"]).tolist() == [1, 4, 7]


class OneHot:
    """A chain's state as a one-hot Z (the embed interface for the synthetic SMDP test)."""

    dim = 5

    def __call__(self, params, obs):  # of an env state: state 0 (the test fills the replay itself)
        return jnp.zeros(obs.carrying.shape[:-1] + (self.dim,)).at[..., 0].set(1.0)


def _chain_trainer(discount="per_decision", layer_norm=False, q_heads=1, x_dropout=0.0, dueling=False):
    cfg = dataclasses.replace(TINY, batch_size=64, discount=discount, loss="mse", layer_norm=layer_norm,
                              q_heads=q_heads, x_dropout=x_dropout, dueling=dueling)
    two = (Skill("GoTo(door)", "goto", 4), Skill("GoTo(key)", "goto", 5))  # two actions: left, right
    return Trainer(cfg, M.make("MultiRoom-N2-S4"), OneHot(), OraclePolicy(two), two)


@pytest.mark.parametrize("layer_norm,q_heads,dueling", [(False, 1, False), (True, 1, False), (False, 2, False),
                                                        (False, 1, True)])
def test_chain_smdp_learns_the_optimal_policy_and_truncation_bootstraps(layer_norm, q_heads, dueling):
    """A 5-state chain: action 1 moves right, action 0 left; reaching state 4 terminates with reward 1.
    Every transition is in the replay; the greedy policy must go right everywhere. Transitions that end
    by truncation (not termination) must still bootstrap. The LayerNorm ablation (`DDQNConfig.layer_norm`) adds
    a scale and bias per hidden layer, clipped double Q (`q_heads`) a network per head, the dueling one a value
    output beside the advantages; all learn the same values."""
    tr = _chain_trainer(layer_norm=layer_norm, q_heads=q_heads, dueling=dueling)
    rows = []
    for s in range(4):
        for a in (0, 1):
            s2 = min(s + 1, 4) if a == 1 else max(s - 1, 0)
            rows.append((s, a, float(s2 == 4), s2, s2 == 4, s == 1 and a == 0))
    eye = np.eye(5, dtype=np.float32)
    batch = {"z": jnp.asarray(eye[[r[0] for r in rows]]), "a": jnp.asarray([r[1] for r in rows], jnp.int32),
             "r": jnp.asarray([r[2] for r in rows], jnp.float32), "z2": jnp.asarray(eye[[r[3] for r in rows]]),
             "term": jnp.asarray([r[4] for r in rows]), "trunc": jnp.asarray([r[5] for r in rows]),
             "k": jnp.ones(len(rows), jnp.int32)}
    hp = hparams(lr=3e-3, gamma=0.9, target_period=20)
    ts = tr.init(jax.random.PRNGKey(0), hp)
    names = set(ts.params["params"]) if q_heads == 1 else set(ts.params["params"]["VmapQNetwork_0"])
    if q_heads > 1:  # each head its own params, stacked on a leading axis
        assert {x.shape[0] for x in jax.tree.leaves(ts.params)} == {q_heads}
    want = {f"Dense_{i}" for i in range(5 if dueling else 4)}
    assert names == want | ({f"LayerNorm_{i}" for i in range(3)} if layer_norm else set())
    one = replay.add(replay.init(64, jax.tree.map(lambda x: x[0], batch)), batch)
    ts = ts.replace(buffer=jax.tree.map(lambda x: x[None], one))  # the single env group
    step = jax.jit(lambda ts, k: tr._update(ts, hp, k)[0])
    for i in range(1500):
        ts = step(ts, jax.random.PRNGKey(i))
    q = np.asarray(tr.qnet.apply(ts.params, jnp.asarray(eye)))
    assert (q[:4].argmax(1) == 1).all(), q
    # the optimal values: V(s) = 0.9 ** (3 - s) for moving right; state 1 going left was "truncated" but
    # bootstraps, so Q(1, left) = 0.9 * V(0) = 0.9 ** 4, not 0
    np.testing.assert_allclose(q[np.arange(4), 1], 0.9 ** (3 - np.arange(4)), atol=0.05)
    np.testing.assert_allclose(q[1, 0], 0.9 ** 4, atol=0.05)


def test_nan_loss_is_never_applied_and_stops_the_run():
    tr = _chain_trainer()
    hp = hparams(gamma=0.9)
    ts = tr.init(jax.random.PRNGKey(0), hp)
    bad = {"z": jnp.eye(5)[:2], "a": jnp.zeros(2, jnp.int32), "r": jnp.array([jnp.nan, jnp.nan]),
           "z2": jnp.eye(5)[:2], "term": jnp.zeros(2, bool), "trunc": jnp.zeros(2, bool), "k": jnp.ones(2, jnp.int32)}
    one = replay.add(replay.init(8, jax.tree.map(lambda x: x[0], bad)), bad)
    ts = ts.replace(buffer=jax.tree.map(lambda x: x[None], one))
    new, loss, _ = jax.jit(lambda ts: tr._update(ts, hp, jax.random.PRNGKey(1)))(ts)
    assert int(new.nan_step) == 0 and int(new.updates) == 0 and float(loss) == 0.0
    for a, b in zip(jax.tree.leaves(new.params), jax.tree.leaves(ts.params), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(FloatingPointError, match="gradient update 0 of run 0"):
        Run.check_finite({"nan_step": np.array([0, -1])}, chunk=3)


@pytest.fixture(scope="module")
def maze_trainer():
    return Trainer(TINY, M.make("MultiRoom-N2-S4"), OracleCritics(LIB), OraclePolicy(LIB), LIB)


def test_vmapped_seeds_equal_separate_runs_and_same_seed_same_result(maze_trainer):
    tr = maze_trainer
    hp = jax.tree.map(lambda x: jnp.stack([x] * 3), hparams(eps_decay_iters=4, target_period=3))
    keys = jax.random.split(jax.random.PRNGKey(0), 3)

    def run(k, h):  # one chunk: 48 transitions, past learning_starts, so it updates
        return tr.chunk(tr.init(k, h), h)

    batched_fn = jax.jit(jax.vmap(run))  # compiled once, called twice
    batched = batched_fn(keys, hp)
    single = jax.jit(run)
    for i in range(3):
        ts_i, m_i = single(keys[i], jax.tree.map(lambda x: x[i], hp))
        assert int(m_i["updates"]) > 0
        for a, b in zip(jax.tree.leaves(ts_i.params), jax.tree.leaves(batched[0].params), strict=True):
            np.testing.assert_allclose(a, b[i], rtol=1e-5, atol=1e-6)
    again = batched_fn(keys, hp)
    for a, b in zip(jax.tree.leaves(again), jax.tree.leaves(batched), strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_kept_embedding_equals_embedding_the_states_again(maze_trainer):
    """Each step embeds its outcomes once and reads restarted envs' x from the pool's kept embeddings
    (`Trainer._next_x`): after every step of a run in which episodes end and the pool is refreshed, `x` and
    `pool_x` equal `_x` of the current states and of the pool."""
    tr = maze_trainer
    h = hparams(eps_decay_iters=1000, target_period=3)  # exploring: random skills end episodes
    ts = jax.jit(lambda k: tr.init(k, h))(jax.random.PRNGKey(3))
    step, embed = jax.jit(lambda t: tr.iteration(t, h)), jax.jit(lambda s: tr._x(tr._flat(s)))
    ended = 0
    for _ in range(60):  # past MultiRoom-N2-S4's 40-step budget, so every env restarts at least once
        ts, m = step(ts)
        ended += int(m["episodes"])
        np.testing.assert_allclose(np.asarray(ts.x), np.asarray(embed(ts.envs.env_state)), atol=1e-6)
    assert ended >= tr.cfg.n_envs and int(ts.envs.t.max()) >= tr.autoreset.period  # restarts and refreshes ran
    np.testing.assert_allclose(np.asarray(ts.pool_x), np.asarray(jax.jit(tr._grouped_x)(ts.envs.pool)), atol=1e-6)
    assert float(np.asarray(ts.x).std()) > 0.01  # values that vary: not a vacuous match


@pytest.mark.parametrize("field,value", [("n_envs", 0), ("batch_size", -1), ("discount", "sometimes"),
                                         ("loss", "l1"), ("hidden", ()), ("eps_end", 2.0), ("n_step", 0),
                                         ("q_heads", 0)])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"DDQNConfig.{field}|DDQNConfig needs 0 <= {field}"):
        DDQNConfig(**{field: value})
    with pytest.raises(ValueError, match="HParams.gamma"):
        hparams(gamma=1.5)


@pytest.mark.slow  # n-step returns are an ablation (every preset: 1 step); ~65 s
def test_n_step_config_and_a_chunk_on_the_maze():
    with pytest.raises(ValueError, match="DDQNConfig.buffer_size must be a multiple of n_envs"):
        DDQNConfig(n_step=3, n_envs=64, buffer_size=100_001)
    with pytest.raises(ValueError, match="DDQNConfig.learning_starts"):
        DDQNConfig(n_step=3, n_envs=64, learning_starts=100)
    cfg = dataclasses.replace(TINY, n_step=3, learning_starts=24)
    tr = Trainer(cfg, M.make("MultiRoom-N2-S4"), OracleCritics(LIB), OraclePolicy(LIB), LIB)
    hp = hparams(gamma=0.9)
    ts, m = jax.jit(tr.chunk)(tr.init(jax.random.PRNGKey(0), hp), hp)
    assert int(m["updates"]) > 0 and np.isfinite(float(m["loss"])) and int(m["nan_step"]) == -1


def test_critic_gate_turns_a_skill_its_critic_rules_out_into_a_one_step_no_op():
    cfg = dataclasses.replace(TINY, critic_gate=True)
    with pytest.raises(ValueError, match="critic_gate needs gate_lo"):
        Trainer(cfg, M.make("MultiRoom-N2-S4"), OracleCritics(LIB), OraclePolicy(LIB), LIB)
    env = M.make("MultiRoom-N2-S4")
    states = env.reset_batch(jax.random.PRNGKey(3), 4)
    goto_door = jnp.full(4, [s.name for s in LIB].index("GoTo(door)"), jnp.int32)
    embed = OracleCritics(LIB)
    z = embed((), __import__("vfs_jax.vfs", fromlist=["skill_obs"]).skill_obs(states))
    v = np.asarray(z[:, int(goto_door[0])])
    runnable = (v > 0) & (v < 1)  # 1: already facing a door, which no skill runs for
    assert runnable.any()
    runs = Trainer(cfg, env, embed, OraclePolicy(LIB), LIB, gate_lo=(0.0,) * len(LIB)).execute_batch(
        states, goto_door, z)
    assert np.asarray(runs.ran).tolist() == runnable.tolist()  # a gate at 0 is the oracle's own
    blocked = Trainer(cfg, env, embed, OraclePolicy(LIB), LIB, gate_lo=(1.0,) * len(LIB)).execute_batch(
        states, goto_door, z)
    assert not bool(blocked.ran.any()) and np.asarray(blocked.steps).tolist() == [1, 1, 1, 1]
    np.testing.assert_array_equal(np.asarray(blocked.state.agent_pos), np.asarray(states.agent_pos))
    # VFS + X reads [Z, X]: the gate reads the Z part alone (it once compared all 13 + 6 entries with 13 thresholds)
    from vfs_jax.repr.encoders import Concat, Encoder

    both = Concat(embed, Encoder(dim=6, size=25))
    params = both.init(jax.random.PRNGKey(0))
    zx = both(params, __import__("vfs_jax.vfs", fromlist=["skill_obs"]).skill_obs(states))
    assert zx.shape == (4, len(LIB) + 6)
    gated = Trainer(cfg, env, both, OraclePolicy(LIB), LIB, params, gate_lo=(0.0,) * len(LIB))
    np.testing.assert_array_equal(np.asarray(gated._above_gate(zx)), np.asarray(z) > 0)
    assert np.asarray(gated.execute_batch(states, goto_door, zx).ran).tolist() == runnable.tolist()
    ts, m = jax.jit(gated.chunk)(gated.init(jax.random.PRNGKey(0), hparams()), hparams())
    assert int(m["nan_step"]) == -1 and np.isfinite(float(m["loss"]))


def test_eps_greedy_picks_only_allowed_skills_and_all_allowed_draws_what_no_mask_draws():
    from envs.maze import constants as C
    from vfs_jax.rl.ddqn import eps_greedy
    from vfs_jax.skills import available

    lib = default_library()
    allowed = np.asarray(available(lib, M.make("MultiRoom-N4-S5").objects))
    names = [s.name for s, ok in zip(lib, allowed, strict=True) if ok]
    assert names == ["GoTo(door)", "GoTo(goal)", "OpenDoor"]  # no key in MultiRoom: UnlockDoor never runs (A.1)
    assert sum(available(lib, (C.DOOR, C.KEY, C.BALL))) == 9  # KeyCorridor: no box, no goal
    assert available(lib, (C.DOOR, C.KEY, C.BALL))[-1]  # UnlockDoor where a key is placed
    k1, k2 = jax.random.split(jax.random.PRNGKey(0))
    q = jax.random.normal(jax.random.PRNGKey(1), (512, len(lib)))
    q = q.at[:, 2].set(10.0)  # GoTo(box), not a MultiRoom skill, is the greedy choice
    for eps in (0.0, 0.3, 1.0):
        a = np.asarray(eps_greedy(k1, k2, q, eps, allowed))
        assert allowed[a].all()
        every = eps_greedy(k1, k2, q, eps, np.ones(len(lib), bool))
        np.testing.assert_array_equal(every, eps_greedy(k1, k2, q, eps))
    a = np.asarray(eps_greedy(k1, k2, q, 1.0, allowed))
    assert set(a.tolist()) == set(np.flatnonzero(allowed).tolist())  # random picks cover the allowed skills
    greedy = np.asarray(eps_greedy(k1, k2, q, 0.0, allowed))
    np.testing.assert_array_equal(greedy, np.argmax(np.where(allowed, q, -np.inf), -1))


def test_action_mask_acts_and_bootstraps_only_over_skills_above_their_threshold():
    env = M.make("MultiRoom-N2-S4")
    embed = OracleCritics(LIB)
    z = embed((), __import__("vfs_jax.vfs", fromlist=["skill_obs"]).skill_obs(env.reset_batch(jax.random.PRNGKey(4),
                                                                                                 64)))
    off = Trainer(TINY, env, embed, OraclePolicy(LIB), LIB)
    assert off.runnable(z) is None and off.runnable(z, np.ones(len(LIB), bool)).all()  # no ablation: no mask
    cfg = dataclasses.replace(TINY, action_mask=True)
    tr = Trainer(cfg, env, embed, OraclePolicy(LIB), LIB)
    mask = np.asarray(tr.runnable(z))
    np.testing.assert_array_equal(mask, np.asarray(z) > 0)  # no thresholds: the paper's V_hat > 0
    lo = tuple(0.5 if i % 2 else 0.0 for i in range(len(LIB)))
    np.testing.assert_array_equal(np.asarray(Trainer(cfg, env, embed, OraclePolicy(LIB), LIB, gate_lo=lo).runnable(z)),
                                  np.asarray(z) > np.asarray(lo))
    from vfs_jax.rl.ddqn import eps_greedy

    q = jax.random.normal(jax.random.PRNGKey(1), z.shape) + 10.0 * (~mask)  # the masked-out skills look best
    for eps in (0.0, 0.5, 1.0):
        a = np.asarray(eps_greedy(*jax.random.split(jax.random.PRNGKey(2)), q, eps, tr.runnable(z)))
        assert mask[np.arange(len(a)), a].all()  # greedy and random picks alike
    none = np.zeros_like(mask)
    a = np.asarray(eps_greedy(*jax.random.split(jax.random.PRNGKey(2)), q, 0.0, none))
    np.testing.assert_array_equal(a, np.argmax(np.asarray(q), -1))  # a row with no runnable skill picks among all
    hp = hparams(gamma=0.9)
    ts, m = jax.jit(tr.chunk)(tr.init(jax.random.PRNGKey(0), hp), hp)  # the masked target trains
    assert int(m["updates"]) > 0 and np.isfinite(float(m["loss"]))


def test_noop_targets_add_one_exact_no_op_transition_per_gated_skill_hand_computed():
    """`noop_targets`: the loss is the mean over the batch's transitions plus the mean over one transition
    (z, o, r = 0, z' = z) for every skill o the gate stops at a sampled z, each with the Double-DQN target
    gamma * Q_target(z, argmax Q_online(z)); it needs the critic gate. (`train_maze --noop-targets` runs it in the
    compiled chunk.)"""
    env = M.make("MultiRoom-N2-S4")
    embed = OracleCritics(LIB)
    with pytest.raises(ValueError, match="noop_targets needs critic_gate"):
        Trainer(dataclasses.replace(TINY, noop_targets=True), env, embed, OraclePolicy(LIB), LIB)
    cfg = dataclasses.replace(TINY, critic_gate=True, noop_targets=True)
    lo = (0.0,) * len(LIB)
    tr = Trainer(cfg, env, embed, OraclePolicy(LIB), LIB, gate_lo=lo)
    plain = Trainer(dataclasses.replace(cfg, noop_targets=False), env, embed, OraclePolicy(LIB), LIB, gate_lo=lo)
    from vfs_jax.vfs import skill_obs

    z, z2 = (embed((), skill_obs(env.reset_batch(jax.random.PRNGKey(k), 6))) for k in (5, 6))
    batch = {"z": z, "a": jnp.arange(6, dtype=jnp.int32), "r": jnp.asarray([0, 1, 0, 0, 1, 0], jnp.float32), "z2": z2,
             "term": jnp.asarray([0, 1, 0, 0, 0, 0], bool), "trunc": jnp.zeros(6, bool), "k": jnp.full(6, 3, jnp.int32)}
    params = tr.qnet.init(jax.random.PRNGKey(7), z)
    target = tr.qnet.init(jax.random.PRNGKey(8), z)
    g = 0.9
    qo, qt = (np.asarray(tr.qnet.apply(p, z), np.float64) for p in (params, target))
    qo2, qt2 = (np.asarray(tr.qnet.apply(p, z2), np.float64) for p in (params, target))
    b = np.arange(6)
    y = np.asarray(batch["r"]) + g * (1 - np.asarray(batch["term"])) * qt2[b, qo2.argmax(1)]
    real = 0.5 * (qo[b, np.asarray(batch["a"])] - y) ** 2
    gated = np.asarray(z) <= 0.0
    assert gated.any() and (~gated).any()
    y0 = g * qt[b, qo.argmax(1)]
    synth = 0.5 * (qo - y0[:, None]) ** 2
    want = real.mean() + synth[gated].mean()
    np.testing.assert_allclose(float(jax.jit(tr.loss)(params, target, batch, g)[0]), want, rtol=1e-5)
    np.testing.assert_allclose(float(plain.loss(params, target, batch, g)[0]), real.mean(), rtol=1e-5)
    grads = jax.grad(lambda p: tr.loss(p, target, batch, g)[0])(params)  # the synthetic targets train Q too
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(grads))


def test_noop_augment_adds_the_exact_no_op_targets_at_a_copy_with_values_redrawn_below_the_gate():
    """`noop_augment`: the loss gains the `noop_targets` term at z_aug, a copy of each sampled z whose skill values
    are each, with probability p, redrawn in [0, gate): there the gate stops those skills too, so their outcome
    is again an exact no-op. Checked by hand on a drawn copy; refused without noop_targets, outside [0, 1), or
    without a key."""
    with pytest.raises(ValueError, match="noop_augment needs noop_targets"):
        dataclasses.replace(TINY, critic_gate=True, noop_augment=0.5)
    with pytest.raises(ValueError, match=r"noop_augment must be in \[0, 1\)"):
        dataclasses.replace(TINY, critic_gate=True, noop_targets=True, noop_augment=1.0)
    env = M.make("MultiRoom-N2-S4")
    embed = OracleCritics(LIB)
    lo = tuple(0.05 + 0.01 * i for i in range(len(LIB)))
    cfg = dataclasses.replace(TINY, critic_gate=True, noop_targets=True, noop_augment=0.5)
    tr = Trainer(cfg, env, embed, OraclePolicy(LIB), LIB, gate_lo=lo)
    base = Trainer(dataclasses.replace(cfg, noop_augment=0.0), env, embed, OraclePolicy(LIB), LIB, gate_lo=lo)
    from vfs_jax.vfs import skill_obs

    z, z2 = (embed((), skill_obs(env.reset_batch(jax.random.PRNGKey(k), 6))) for k in (5, 6))
    batch = {"z": z, "a": jnp.arange(6, dtype=jnp.int32), "r": jnp.asarray([0, 1, 0, 0, 1, 0], jnp.float32), "z2": z2,
             "term": jnp.asarray([0, 1, 0, 0, 0, 0], bool), "trunc": jnp.zeros(6, bool), "k": jnp.full(6, 3, jnp.int32)}
    params, target = (tr.qnet.init(jax.random.PRNGKey(s), z) for s in (7, 8))
    key, g = jax.random.PRNGKey(3), 0.9
    z_aug = np.asarray(noop.gated_copy(tr, z, jax.random.fold_in(key, 1)))
    changed = z_aug != np.asarray(z)
    assert changed.any() and (~changed).any()
    assert (z_aug[changed] < np.broadcast_to(np.asarray(lo), z.shape)[changed]).all()  # each redrawn one is gated
    qo, qt = (np.asarray(tr.qnet.apply(p, z_aug), np.float64) for p in (params, target))
    gated = z_aug <= np.asarray(lo)
    y0 = g * qt[np.arange(6), qo.argmax(1)]
    extra = (0.5 * (qo - y0[:, None]) ** 2)[gated].mean()
    got = float(jax.jit(tr.loss)(params, target, batch, g, key)[0])
    np.testing.assert_allclose(got, float(base.loss(params, target, batch, g, key)[0]) + extra, rtol=1e-5)
    with pytest.raises(ValueError, match="draws its states from `key`"):
        tr.loss(params, target, batch, g)
    up = Trainer(dataclasses.replace(cfg, noop_augment_up=1.0), env, embed, OraclePolicy(LIB), LIB, gate_lo=lo)
    z_up = np.asarray(noop.gated_copy(up, z, jax.random.fold_in(key, 1)))
    lo_b = np.broadcast_to(np.asarray(lo), z.shape)
    np.testing.assert_array_equal(z_up < lo_b, z_aug != np.asarray(z))  # the same ones below (same draws) ...
    assert ((z_up >= lo_b) & (z_up <= 1.0) | (z_up < lo_b)).all() and not np.isin(z_up, np.asarray(z)).all()
    with pytest.raises(ValueError, match="noop_augment_up needs noop_augment"):
        dataclasses.replace(cfg, noop_augment=0.0, noop_augment_up=0.5)


def test_noop_achieved_also_covers_the_skills_read_as_achieved():
    """`noop_achieved`: a skill whose value is at or above its "achieved" threshold gets the same exact no-op
    target as a gated one (the executor does not start a skill that has succeeded); needs gate_hi."""
    env = M.make("MultiRoom-N2-S4")
    embed = OracleCritics(LIB)
    cfg = dataclasses.replace(TINY, critic_gate=True, noop_targets=True, noop_achieved=True)
    lo, hi = (0.0,) * len(LIB), (0.95,) * len(LIB)
    with pytest.raises(ValueError, match="noop_achieved needs gate_hi"):
        Trainer(cfg, env, embed, OraclePolicy(LIB), LIB, gate_lo=lo)
    tr = Trainer(cfg, env, embed, OraclePolicy(LIB), LIB, gate_lo=lo, gate_hi=hi)
    z = jnp.asarray(np.random.default_rng(0).uniform(0, 1, (6, len(LIB))), jnp.float32)
    z = z.at[:, 0].set(0.0).at[:, 1].set(0.97)  # skill 0 gated, skill 1 achieved everywhere
    params, target = (tr.qnet.init(jax.random.PRNGKey(s), z) for s in (7, 8))
    q = tr.q_values(params, z)
    g = 0.9
    qo, qt = np.asarray(q, np.float64), np.asarray(tr.qnet.apply(target, z), np.float64)
    covered = (np.asarray(z) <= 0.0) | (np.asarray(z) >= 0.95)
    assert covered[:, 1].all() and (~covered).any()
    y0 = g * qt[np.arange(6), qo.argmax(1)]
    want = (0.5 * (qo - y0[:, None]) ** 2)[covered].mean()
    np.testing.assert_allclose(float(noop.loss(tr, target, z, q, g)), want, rtol=1e-5)
    with pytest.raises(ValueError, match="noop_achieved needs noop_targets"):
        dataclasses.replace(TINY, critic_gate=True, noop_achieved=True)
