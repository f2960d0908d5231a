"""`experiments.maze_tables --merge`: another call's tables (a device call's, brought back) join a results folder's
as if that call had written there; tables of another kind are refused and nothing is written."""

import json

import pytest

from experiments import maze_tables as MT
from vfs_jax.run import write_json

META = {"preset": "cpu", "reduced": True, "critics": "learned", "policies": "learned", "critic_gate": True,
        "skills": "runs/skills/cpu", "skills_fingerprint": "e98c40de9541", "seeds": 1, "layouts": 20,
        "repr": "vae", "repr_dim": 13, "noop_targets": True, "noop_augment": 0.0, "backend": "cpu",
        "device_kind": "cpu", "transfer_source": "KeyCorridorGoal-S6R3", "date": "2026-12-25",
        "command": "python -m experiments.train_maze --repr vae", "wall_s": 60.0}


def _row(s, commit):
    cell = {"success": s, "ci95": [0.0, 1.0], "spl": s, "mean_skills": 3.0, "n": 20}
    return {"eps_0.05": cell, "eps_0.0": cell, "run": {"commit": commit, "date": "d", "command": "c",
                                                     "explore_noop": True, "device": "cpu"}}


def _tables(folder, meta, rows1, rows2):
    write_json(folder / "table1.json", {**meta, "rows": rows1})
    write_json(folder / "table2.json", {**meta, "rows": rows2})
    write_json(folder / "sweep.json", {**meta, "sweeps": {t: {"chosen": 0} for t in rows1}})


def test_a_device_calls_rows_join_the_folder_and_keep_their_run(tmp_path):
    dst, src = tmp_path / "dst", tmp_path / "gpu" / "vae"
    dst.mkdir()
    (src / "partial").mkdir(parents=True)
    _tables(dst, {**META, "commit": "aaa"}, {"MultiRoom-N2-S4": _row(0.1, "aaa"), "MultiRoom-N6": _row(0.2, "aaa")},
            {"MultiRoom-N4-S5": _row(0.3, "aaa")})
    # the device's checkout spells the skills folder from its own root: the same fingerprint, the same skills
    gpu = {**META, "commit": "bbb", "skills": "/device/root/runs/skills/cpu", "backend": "gpu",
           "device_kind": "NVIDIA H100 80GB HBM3"}
    _tables(src / "partial", gpu, {"MultiRoom-N6": _row(0.9, "bbb"), "KeyCorridorGoal-S6R3": _row(0.8, "bbb")},
            {"MultiRoom-N4-S5": _row(0.7, "bbb")})  # a call cut off after its tasks: only partial/ holds them
    MT.main([str(dst), "--merge", str(src)])
    t1 = json.loads((dst / "table1.json").read_text())
    assert set(t1["rows"]) == {"MultiRoom-N2-S4", "MultiRoom-N6", "KeyCorridorGoal-S6R3"} and not t1["partial"]
    assert t1["rows"]["MultiRoom-N2-S4"]["run"]["commit"] == "aaa"  # the folder's other row stays as it was
    assert t1["rows"]["MultiRoom-N6"]["eps_0.05"]["success"] == 0.9 and t1["rows"]["MultiRoom-N6"]["run"][
        "commit"] == "bbb"
    t2 = json.loads((dst / "table2.json").read_text())["rows"]  # the device call trained the source: its Table 2
    assert t2["MultiRoom-N4-S5"]["eps_0.05"]["success"] == 0.7
    assert set(json.loads((dst / "sweep.json").read_text())["sweeps"]) == set(t1["rows"])
    assert "KeyCorridorGoal-S6R3" in (dst / "table1.md").read_text()


def test_tables_of_another_kind_are_refused_and_nothing_is_written(tmp_path):
    dst, src = tmp_path / "dst", tmp_path / "src"
    dst.mkdir()
    src.mkdir()
    _tables(dst, {**META, "commit": "aaa"}, {"MultiRoom-N2-S4": _row(0.1, "aaa")}, {})
    before = (dst / "table1.json").read_text()
    _tables(src, {**META, "repr_dim": 26, "commit": "bbb"}, {"MultiRoom-N6": _row(0.9, "bbb")}, {})
    with pytest.raises(SystemExit, match="another kind of run.*repr_dim: 13 in .*26 in"):
        MT.main([str(dst), "--merge", str(src)])
    other_skills = {**META, "skills_fingerprint": "f00d", "commit": "bbb"}
    _tables(src, other_skills, {"MultiRoom-N6": _row(0.9, "bbb")}, {})
    with pytest.raises(SystemExit, match="skills_fingerprint"):
        MT.main([str(dst), "--merge", str(src)])
    assert (dst / "table1.json").read_text() == before and not (dst / "replaced").exists()
    with pytest.raises(SystemExit, match="no table1.json in"):
        MT.main([str(dst), "--merge", str(tmp_path / "none")])
    with pytest.raises(SystemExit, match="--replace-other applies to --merge only"):
        MT.main([str(dst), "--replace-other"])
    # asked to, the folder's tables of the other kind are set aside (kept), and the call's rows alone are written
    MT.main([str(dst), "--merge", str(src), "--replace-other"])
    kept = list((dst / "replaced").iterdir())
    assert len(kept) == 1 and (kept[0] / "table1.json").read_text() == before
    assert set(json.loads((dst / "table1.json").read_text())["rows"]) == {"MultiRoom-N6"}
