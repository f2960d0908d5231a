"""The table-top collector: chained trajectories on C MuJoCo, values, resume, refusal of another config."""

import jax
import numpy as np
import pytest

from envs.manip import skills as mskills
from vfs_jax.data import shards as S
from vfs_jax.data.collect import CollectConfig, Collector

pytestmark = pytest.mark.xdist_group("manip_collect")
CFG = CollectConfig(task="Tabletop-O5", backend="c", trajectories=3, chain=3, shards=2, seed=3)


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    folder = tmp_path_factory.mktemp("collect")
    col = Collector(CFG, threads=2)
    col.run(folder, progress=False)
    return col, folder


def test_shards_hold_chained_trajectories(collected):
    _, folder = collected
    assert S.complete_shards(folder) == 2 and S.read_manifest(folder)["config"]["chain"] == 3
    sh = S.read_shard(S.shard_path(folder, 0))
    assert sh["rgb"].shape == (3, 4, 64, 64, 3) and sh["skill"].shape == (3, 3)
    # values are gamma ** T on success, 0 otherwise; T is 0 (relation held) or 14
    expect = np.where(sh["success"], np.float32(mskills.GAMMA) ** sh["steps"].astype(np.float32), 0.0)
    np.testing.assert_allclose(sh["value"], expect, rtol=1e-6)
    assert set(np.unique(sh["steps"])) <= {0, mskills.CONTROL_STEPS}
    assert sh["success"].mean() >= 0.6
    # the closed form at each observation: the executed skill's value agrees with it where it succeeded
    b_i, t_i = np.indices(sh["skill"].shape)
    closed = sh["closed"][b_i, t_i, sh["skill"]]
    np.testing.assert_allclose(sh["value"][sh["success"]], closed[sh["success"]], rtol=1e-6)
    cases = np.array([0.0, 1.0, mskills.GAMMA ** 14])
    assert (np.abs(sh["closed"][..., None] - cases).min(-1) < 1e-5).all()
    # consecutive steps chain: after a successful move of A near B, the state records A near B
    state = sh["state"]
    assert state.shape[-1] == 3 * 10 + 10 + 10 + 3 and (sh["depth"] > 0).all()
    a, b = (np.asarray(x) for x in mskills.skill_objects(sh["skill"].astype(np.int32)))
    pos = state[..., :30].reshape(*state.shape[:2], 10, 3)
    for i, t in zip(*np.nonzero(sh["success"]), strict=True):
        gap = np.linalg.norm(pos[i, t + 1, a[i, t], :2] - pos[i, t + 1, b[i, t], :2])
        assert gap - mskills.goals.RADII[a[i, t]] - mskills.goals.RADII[b[i, t]] < mskills.goals.NEAR


def test_resume_rewrites_the_same_shard(collected):
    col, folder = collected
    first = S.read_shard(S.shard_path(folder, 1))
    S.shard_path(folder, 1).unlink()
    col.run(folder, progress=False)
    again = S.read_shard(S.shard_path(folder, 1))
    for k in S.KEYS:
        np.testing.assert_array_equal(first[k], again[k], err_msg=k)


def test_another_config_is_refused(collected):
    _, folder = collected
    other = Collector.__new__(Collector)
    other.cfg = CollectConfig(task="Tabletop-O5", backend="c", trajectories=3, chain=4, shards=2, seed=3)
    with pytest.raises(ValueError, match="differs in \\['chain'\\]"):
        other.run(folder, progress=False)


def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match="CollectConfig.backend must be one of"):
        CollectConfig(backend="gpu")
    with pytest.raises(ValueError, match="CollectConfig.chain must be a positive int"):
        CollectConfig(chain=0)
    with pytest.raises(ValueError, match="CollectConfig.task"):
        CollectConfig(task="Tabletop-O7")


def test_same_seed_same_shard(collected):
    col, folder = collected
    again = col.shard(0)
    first = S.read_shard(S.shard_path(folder, 0))
    for k in S.KEYS:
        np.testing.assert_array_equal(np.asarray(again[k], S.KEYS[k]), first[k], err_msg=k)
    assert jax.devices()[0].platform == "cpu"
