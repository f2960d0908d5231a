"""replay_probe on a hand-built checkpoint tree: the shares it reports against counts made by hand, and its
refusals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments import replay_probe
from vfs_jax.repr.online import OnlineEncoder
from vfs_jax.rl.ddqn import QNetwork
from vfs_jax.vfs import SkillObs


def _tree(runs=2, cap=8, k=13, hidden=(4,)):
    rng = np.random.default_rng(0)
    z = rng.random((runs, 1, cap, k)).astype(np.float32)
    z2 = z.copy()
    z2[:, :, :3] += 0.5  # slots 0-2 changed Z; the other five are no-ops
    a = np.tile(np.array([0, 0, 11, 0, 4, 4, 4, 4], np.int32), (runs, 1, 1))
    steps = np.tile(np.array([6, 2, 1, 1, 1, 1, 1, 1], np.int32), (runs, 1, 1))
    r = np.zeros((runs, 1, cap), np.float32)
    r[:, :, 2] = 0.9
    ps = [QNetwork(hidden, k).init(jax.random.PRNGKey(i), jnp.zeros(k))["params"] for i in range(runs)]
    params = jax.tree.map(lambda *x: np.stack(x), *ps)
    return {"buffer": {"data": {"z": z, "z2": z2, "a": a, "k": steps, "r": r},
                       "pos": np.zeros((runs, 1), np.int32), "size": np.full((runs, 1), cap, np.int32)},
            "params": {"params": params}}, ps


def test_probe_counts_match_the_hand_counts():
    tree, ps = _tree()
    res = replay_probe.probe(tree, (4,), last=8)
    assert len(res) == 2
    for run, r in enumerate(res):
        assert r["transitions"] == 8 and r["rewarded"] == pytest.approx(1 / 8) and r["noop"] == pytest.approx(5 / 8)
        s = {x["skill"]: x for x in r["skills"]}
        assert s["GoTo(door)"]["taken_share"] == pytest.approx(3 / 8)
        assert s["GoTo(door)"]["mean_steps"] == pytest.approx(3.0)
        assert s["GoTo(door)"]["noop_share"] == pytest.approx(1 / 3)
        assert s["GoTo(goal)"]["noop_share"] == 1.0 and s["OpenDoor"]["noop_share"] == 0.0
        assert s["Pickup(key)"]["mean_steps"] is None  # never taken
        q = QNetwork((4,), 13).apply({"params": ps[run]}, tree["buffer"]["data"]["z"][run, 0])
        greedy = np.asarray(q).argmax(-1)
        for o, x in enumerate(r["skills"]):
            assert x["greedy_share"] == pytest.approx(np.mean(greedy == o))
    assert replay_probe.probe(tree, (4,), last=3)[0]["transitions"] == 3  # newest first: slots 7, 6, 5


def test_refusals(tmp_path):
    with pytest.raises(SystemExit, match="no checkpoints"):
        replay_probe.load(tmp_path)
    tree, _ = _tree()
    tree["buffer"]["data"]["z"] = np.zeros((2, 1, 8, 25, 25, 3), np.float32)  # not [runs, groups, capacity, k]
    with pytest.raises(SystemExit, match="expected Z of shape"):
        replay_probe.probe(tree, (4,), last=8)
    tree, _ = _tree()
    with pytest.raises(SystemExit, match="holds Z, but the run's config names an online encoder"):
        replay_probe.probe(tree, (4,), last=8, online=OnlineEncoder("raw", 13))
    obs_tree, _, _ = _obs_tree()
    with pytest.raises(SystemExit, match="holds observations, but the run's config names no online encoder"):
        replay_probe.probe(obs_tree, (4,), last=8)


def _obs_tree(runs=1, cap=8):
    """An online encoder's replay: observations (7x7 grids and the carried object), slots 0-2 changed by their skill."""
    rng = np.random.default_rng(1)
    image = rng.integers(0, (10, 6, 3), (runs, 1, cap, 7, 7, 3)).astype(np.uint8)  # type, colour, state in range
    carrying = np.zeros((runs, 1, cap, 2), np.uint8)
    image2, carrying2 = image.copy(), carrying.copy()
    image2[:, :, :2, 3, 3, 0] += 1  # slots 0 and 1: the grid changed
    carrying2[:, :, 2] = 5  # slot 2: only the carried object changed
    tree, _ = _tree(runs, cap)
    enc = OnlineEncoder("raw", 13)
    q = QNetwork((4,), 13).init(jax.random.PRNGKey(0), jnp.zeros(13))
    params = {"q": jax.tree.map(lambda x: np.asarray(x)[None], q), "repr": jax.tree.map(
        lambda x: np.asarray(x)[None], enc.init(jax.random.PRNGKey(1)))}
    data = {**tree["buffer"]["data"], "z": {"image": image, "carrying": carrying},
            "z2": {"image": image2, "carrying": carrying2}}
    data = jax.tree.map(lambda x: x[:runs], data)
    return {"buffer": {**tree["buffer"], "data": data}, "params": params}, enc, (q, image, carrying)


def test_an_online_encoders_replay_is_read_through_its_own_encoder():
    tree, enc, (q, image, carrying) = _obs_tree()
    r = replay_probe.probe(tree, (4,), last=8, online=enc)[0]
    assert r["transitions"] == 8 and r["noop"] == pytest.approx(5 / 8)  # an unchanged observation is a no-op
    assert np.isfinite(r["q_std_over_states"])
    p_repr = jax.tree.map(lambda x: x[0], tree["params"]["repr"])
    z = enc(p_repr, SkillObs(image=image[0, 0], carrying=carrying[0, 0]))
    greedy = np.asarray(QNetwork((4,), 13).apply(q, z)).argmax(-1)
    for o, x in enumerate(r["skills"]):
        assert x["greedy_share"] == pytest.approx(np.mean(greedy == o))


def test_decodable_reads_a_linear_code_and_not_noise():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(400, 5))
    z = x @ rng.normal(size=(5, 3)) + 0.5
    assert replay_probe.decodable(x, z) > 0.99
    assert replay_probe.decodable(rng.normal(size=(400, 5)), z) < 0.1  # features that carry nothing of z
    # repeated states (no-ops) collapse to one row each: ten copies read the same as one
    noisy = z + rng.normal(size=z.shape)
    assert replay_probe.decodable(np.tile(x, (10, 1)), np.tile(noisy, (10, 1))) == pytest.approx(
        replay_probe.decodable(x, noisy))
    with pytest.raises(ValueError, match="at least 4 distinct"):
        replay_probe.decodable(np.ones((50, 2)), np.ones((50, 3)))
    with pytest.raises(ValueError, match="the same n"):
        replay_probe.decodable(x, z[:10])


def test_the_z_read_out_of_an_online_run_and_its_refusal():
    tree, enc, _ = _obs_tree()
    p_repr = jax.tree.map(lambda x: x[0], tree["params"]["repr"])
    r = replay_probe.probe(tree, (4,), last=8, online=enc, z_of=lambda o: enc(p_repr, o)[:, :3])[0]
    assert r["x_std_over_states"] > 0 and r["fresh_x_std_over_states"] > 0 and r["z_std_over_states"] > 0
    assert np.isfinite(r["z_from_x_r2"]) and np.isfinite(r["z_from_fresh_x_r2"])
    z_tree, _ = _tree()
    with pytest.raises(SystemExit, match="--skills reads Z from an online encoder"):
        replay_probe.probe(z_tree, (4,), last=8, z_of=lambda o: o)
