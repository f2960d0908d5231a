"""Online baselines (Raw, VAE, CURL) under the DDQN: the random shift on a hand case, a DDQN update moves
both the encoder's and the Q-network's params, the replay holds uint8 observations, and the skill-value
options are refused."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from envs.maze import constants as C
from vfs_jax.repr.online import KINDS, OnlineEncoder, random_shift
from vfs_jax.rl import replay
from vfs_jax.rl.ddqn import DDQNConfig, Trainer, hparams
from vfs_jax.skills import OraclePolicy, default_library
from vfs_jax.vfs import SkillObs, skill_obs

LIB = default_library()
TASK = "KeyCorridorGoal-S3R3"  # 7x7
CFG = DDQNConfig(n_envs=4, iters_per_chunk=3, buffer_size=64, batch_size=8, learning_starts=8, hidden=(16,))


def test_random_shift_moves_the_grid_and_fills_with_walls():
    img = np.zeros((1, 5, 5, 3), np.uint8)
    img[0, ..., 0] = C.EMPTY
    img[0, 2, 3] = (C.KEY, 1, 0)
    obs = SkillObs(image=jnp.asarray(img), carrying=jnp.zeros((1, 2), jnp.uint8))
    assert (np.asarray(random_shift(obs, jax.random.PRNGKey(0), 0).image) == img).all()  # no shift: identity
    for seed in range(6):
        out = np.asarray(random_shift(obs, jax.random.PRNGKey(seed), 1).image)[0]
        (x, y), = np.argwhere(out[..., 0] == C.KEY)
        dx, dy = x - 2, y - 3
        assert abs(dx) <= 1 and abs(dy) <= 1
        # the cells shifted out are replaced by walls on the opposite side
        if dx == 1:
            assert (out[0, :, 0] == C.WALL).all()
        if dy == -1:
            assert (out[:, 4, 0] == C.WALL).all()


def test_online_encoder_validates_its_fields():
    with pytest.raises(ValueError, match="kind"):
        OnlineEncoder("pca")
    enc = OnlineEncoder("raw", size=7)
    with pytest.raises(ValueError, match="pass the skills' critics"):
        Trainer(DDQNConfig(critic_gate=True), M.make(TASK), enc, OraclePolicy(LIB), LIB, gate_lo=(0.0,) * 13)
    with pytest.raises(ValueError, match="action_mask masks Q by the Z"):
        Trainer(DDQNConfig(action_mask=True), M.make(TASK), enc, OraclePolicy(LIB), LIB, gate_lo=(0.0,) * 13)


def _with_transitions(ts):
    """The replay with a few transitions between the envs' start states (the loop's own writes are tested
    with Z(s))."""
    obs = skill_obs(jax.tree.map(lambda x: x[0], ts.envs.env_state))
    n = obs.image.shape[0]
    rows = {"z": obs, "a": jnp.arange(n, dtype=jnp.int32), "r": jnp.ones(n), "z2": jax.tree.map(lambda x: x[::-1], obs),
            "term": jnp.zeros(n, bool), "trunc": jnp.zeros(n, bool), "k": jnp.ones(n, jnp.int32)}
    buf = replay.add(replay.add(jax.tree.map(lambda x: x[0], ts.buffer), rows), rows)
    ts = ts.replace(buffer=jax.tree.map(lambda x: x[None], buf))
    return ts


@pytest.mark.parametrize("kind", KINDS)
def test_a_ddqn_update_trains_the_encoder_and_the_q_network(kind):
    tr = Trainer(CFG, M.make(TASK), OnlineEncoder(kind, dim=6, size=7), OraclePolicy(LIB), LIB)
    hp = hparams(lr=1e-3, gamma=0.9)
    ts = jax.jit(tr.init)(jax.random.PRNGKey(0), hp)
    chex.assert_shape(ts.buffer.data["z"].image, (1, 64, 7, 7, 3))  # one env group: uint8 observations
    assert ts.buffer.data["z"].image.dtype == jnp.uint8
    ts = _with_transitions(ts)
    new, loss, _ = jax.jit(lambda ts: tr._update(ts, hp, jax.random.PRNGKey(1)))(ts)
    assert int(new.nan_step) == -1 and int(new.updates) == 1 and np.isfinite(float(loss))
    moved = lambda a, b: any(not np.allclose(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b),
                                                                    strict=True))
    assert moved(new.params["q"], ts.params["q"]) and moved(new.params["repr"]["encoder"], ts.params["repr"]["encoder"])
    if kind == "vae":
        assert moved(new.params["repr"]["decoder"], ts.params["repr"]["decoder"])
    if kind == "curl":
        assert moved(new.params["repr"]["w"], ts.params["repr"]["w"])
    q, z = tr.act(new.params, jax.tree.map(lambda x: x[0], new.envs.env_state))
    chex.assert_shape(q, (4, len(LIB)))
    assert z is None


def test_vfs_beside_an_online_encoder_trains_under_the_ddqn():
    """VFS + VAE (the appendix's combination): Q reads [Z, X] (13 + 6), the update moves Q and the VAE."""
    from vfs_jax.repr import OracleCritics
    from vfs_jax.repr.encoders import Concat

    tr = Trainer(CFG, M.make(TASK), Concat(OracleCritics(LIB), OnlineEncoder("vae", dim=6, size=7)),
                 OraclePolicy(LIB), LIB)
    assert tr.online
    hp = hparams(lr=1e-3, gamma=0.9)
    ts = jax.jit(tr.init)(jax.random.PRNGKey(0), hp)
    chex.assert_shape(ts.params["q"]["params"]["Dense_0"]["kernel"], (19, 16))
    ts = _with_transitions(ts)
    new, loss, _ = jax.jit(lambda ts: tr._update(ts, hp, jax.random.PRNGKey(1)))(ts)
    assert int(new.nan_step) == -1 and np.isfinite(float(loss))
    for part in ("encoder", "decoder"):
        assert not all(np.allclose(a, b) for a, b in zip(jax.tree.leaves(new.params["repr"][part]),
                                                          jax.tree.leaves(ts.params["repr"][part]), strict=True))
