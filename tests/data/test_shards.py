"""Skill-transition shards: round trip, flattening to transitions, atomic writes, corrupt files."""

import numpy as np
import pytest

from vfs_jax.data import shards as S


def _arrays(b=2, l=3, s=4, seed=0):
    r = np.random.default_rng(seed)
    return {"rgb": r.integers(0, 255, (b, l + 1, s, s, 3)), "depth": r.integers(0, 2000, (b, l + 1, s, s)),
            "state": r.normal(size=(b, l + 1, 5)), "closed": r.choice([0.0, 0.75, 1.0], (b, l + 1, 90)), "skill": r.integers(0, 90, (b, l)),
            "success": r.random((b, l)) < 0.5, "steps": r.choice([0, 14], (b, l)), "value": r.random((b, l))}


def test_round_trip_and_transitions(tmp_path):
    a = _arrays()
    S.write_shard(tmp_path, 0, a)
    S.write_shard(tmp_path, 1, _arrays(seed=1))
    assert S.complete_shards(tmp_path) == 2 and not list(tmp_path.glob("*.tmp*"))
    got = S.read_shard(S.shard_path(tmp_path, 0))
    for k, dtype in S.KEYS.items():
        assert got[k].dtype == dtype
        np.testing.assert_array_equal(got[k], np.asarray(a[k], dtype))
    t = S.transitions(got)
    assert t["skill"].shape == (6,) and t["rgb"].shape == (6, 4, 4, 3) and t["next_state"].shape == (6, 5)
    # transition (trajectory 1, step 2): before = obs[1, 2], after = obs[1, 3]
    np.testing.assert_array_equal(t["rgb"][5], got["rgb"][1, 2])
    np.testing.assert_array_equal(t["next_rgb"][5], got["rgb"][1, 3])
    assert t["value"][5] == got["value"][1, 2]
    per = S.bytes_per_transition(got)
    assert per == pytest.approx(sum(v.nbytes for v in got.values()) / 6)


def test_missing_array_is_refused(tmp_path):
    a = _arrays()
    del a["value"]
    with pytest.raises(ValueError, match="missing arrays \\['value'\\]"):
        S.write_shard(tmp_path, 0, a)


def test_corrupt_shard_names_the_file(tmp_path):
    path = S.write_shard(tmp_path, 0, _arrays())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(S.CorruptShard, match="shard_00000.npz"):
        S.read_shard(path)
    path.write_bytes(b"not a zip")
    with pytest.raises(S.CorruptShard, match="cannot be read"):
        S.read_shard(path)
