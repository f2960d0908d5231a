"""The critic gate and the exact no-op targets read apart from the DDQN's input (`Trainer.critics`,
`vfs_jax.rl.noop`): for a baseline whose input holds no Z(s), the skills' own critics decide what starts and
which no-op targets a state trains, exactly as they do for VFS."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from vfs_jax.repr import OracleCritics
from vfs_jax.repr.encoders import Encoder
from vfs_jax.repr.online import OnlineEncoder
from vfs_jax.rl import noop
from vfs_jax.rl.ddqn import DDQNConfig, Trainer, hparams
from vfs_jax.skills import OraclePolicy, default_library
from vfs_jax.vfs import skill_obs

LIB = default_library()
LO = (0.0,) * len(LIB)
CFG = DDQNConfig(n_envs=8, iters_per_chunk=6, buffer_size=256, batch_size=16, learning_starts=16, hidden=(32, 32, 32),
                 critic_gate=True, noop_targets=True)
HP = hparams(eps_decay_iters=4, target_period=3)


def _chunk(tr, key=0):
    ts, m = jax.jit(lambda k: tr.chunk(tr.init(k, HP), HP))(jax.random.PRNGKey(key))
    assert int(m["updates"]) > 0 and int(m["nan_step"]) == -1
    return ts, m


@pytest.mark.slow  # CI runs the critics-apart path in the two baseline tests below; ~105 s
def test_reading_the_critics_apart_equals_reading_them_from_z():
    """With the critics as the DDQN's own input, the gate read apart gives the same chunk (same params, loss and
    replay), and the replay's kept mask "g" is the gate's reading of each stored Z."""
    env = M.make("MultiRoom-N2-S4")
    crit = OracleCritics(LIB)
    inx = Trainer(CFG, env, crit, OraclePolicy(LIB), LIB, gate_lo=LO)
    apart = Trainer(CFG, env, crit, OraclePolicy(LIB), LIB, gate_lo=LO, critics=crit)
    (a, ma), (b, mb) = _chunk(inx), _chunk(apart)
    assert "g" not in a.buffer.data and b.buffer.data["g"].shape == (1, 256, len(LIB))
    np.testing.assert_allclose(float(ma["loss"]), float(mb["loss"]), rtol=1e-6)
    for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params), strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-7)
    n = int(b.buffer.size[0])
    z, g = np.asarray(b.buffer.data["z"][0, :n]), np.asarray(b.buffer.data["g"][0, :n])
    np.testing.assert_array_equal(g, z <= 0.0)
    assert g.any() and (~g).any()


def test_a_baseline_encoder_runs_on_the_gated_skills_and_trains_the_kept_no_op_targets():
    """A frozen encoder (no Z in its code) with the critics apart: the gate reads the critics (a gate at 1 stops
    every skill: one-step no-ops, z' = z), the replay keeps the critics' mask, and the no-op loss over that mask
    is the hand-computed mean over the gated skills."""
    env = M.make("MultiRoom-N2-S4")
    crit, enc = OracleCritics(LIB), Encoder(dim=6, size=25)
    params = enc.init(jax.random.PRNGKey(0))
    tr = Trainer(CFG, env, enc, OraclePolicy(LIB), LIB, params, gate_lo=LO, critics=crit)
    states = env.reset_batch(jax.random.PRNGKey(3), 4)
    q, zg = tr.act(tr.qnet.init(jax.random.PRNGKey(1), jnp.zeros((1, 6))), states)
    assert q.shape == (4, len(LIB))
    np.testing.assert_array_equal(np.asarray(zg), np.asarray(crit((), skill_obs(states))))  # the critics, not x
    blocked = Trainer(CFG, env, enc, OraclePolicy(LIB), LIB, params, gate_lo=(1.0,) * len(LIB), critics=crit)
    tb, _ = _chunk(blocked)  # one compiled chunk (the gate at 0 is `test_reading_the_critics_apart...`'s)
    n = int(tb.buffer.size[0])
    d = jax.tree.map(lambda x: np.asarray(x[0, :n]), tb.buffer.data)
    assert d["z"].shape[-1] == 6 and (d["k"] == 1).all() and d["g"].all()
    np.testing.assert_allclose(d["z"], d["z2"], atol=1e-6)  # the same observation (embedded in two batches)
    # the no-op loss over a given mask, by hand
    x = jnp.asarray(d["z"][:5])
    gated = jnp.asarray(np.random.default_rng(0).random((5, len(LIB))) < 0.4)
    on, target = (tr.qnet.init(jax.random.PRNGKey(s), x) for s in (7, 8))
    qo, qt = (np.asarray(tr.qnet.apply(p, x), np.float64) for p in (on, target))
    y0 = 0.9 * qt[np.arange(5), qo.argmax(1)]
    want = (0.5 * (qo - y0[:, None]) ** 2)[np.asarray(gated)].mean()
    got = noop.loss(tr, target, x, tr.qnet.apply(on, x), 0.9, gated)
    np.testing.assert_allclose(float(got), want, rtol=1e-5)


def test_an_online_encoder_with_the_critics_apart_keeps_the_mask_beside_its_observations():
    env = M.make("KeyCorridorGoal-S3R3")
    cfg = dataclasses.replace(CFG, n_envs=4, iters_per_chunk=3, buffer_size=64, batch_size=8, learning_starts=8,
                              hidden=(16,))
    tr = Trainer(cfg, env, OnlineEncoder("raw", dim=6, size=7), OraclePolicy(LIB), LIB, gate_lo=LO,
                 critics=OracleCritics(LIB))
    ts, _ = _chunk(tr)
    assert ts.buffer.data["z"].image.dtype == jnp.uint8 and ts.buffer.data["g"].shape == (1, 64, len(LIB))
    _, zg = tr.act(ts.params, jax.tree.map(lambda x: x[0], ts.envs.env_state))
    assert zg.shape == (4, len(LIB))


def test_the_critics_apart_refuse_what_needs_z_in_the_input():
    env, crit, enc = M.make("MultiRoom-N2-S4"), OracleCritics(LIB), Encoder(dim=6, size=25)
    with pytest.raises(ValueError, match="critics are read by the critic gate only"):
        Trainer(dataclasses.replace(CFG, critic_gate=False, noop_targets=False), env, enc, OraclePolicy(LIB), LIB,
                critics=crit)
    with pytest.raises(ValueError, match="noop_augment redraws the Z"):
        Trainer(dataclasses.replace(CFG, noop_augment=0.3), env, enc, OraclePolicy(LIB), LIB, gate_lo=LO,
                critics=crit)
    with pytest.raises(ValueError, match="action_mask masks Q by the Z"):
        Trainer(dataclasses.replace(CFG, action_mask=True), env, enc, OraclePolicy(LIB), LIB, gate_lo=LO,
                critics=crit)
