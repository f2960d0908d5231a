"""`train_maze --repr cpc --preset smoke` end to end: the encoder trained by `train_repr` (smoke), then the
same DDQN and skills over its embedding; the tables show the paper's CPC row beside ours."""

import json

import pytest

from experiments import train_maze as T
from experiments import train_repr as R


def test_a_baseline_encoder_trains_and_runs_under_the_ddqn(tmp_path):
    enc = tmp_path / "enc"
    T.main(["--preset", "smoke", "--repr", "cpc", "--repr-dir", str(enc), "--out", str(tmp_path / "maze")])
    info = json.loads((enc / "encoder.json").read_text())
    assert info["method"] == "cpc" and info["dim"] == 13 and info["size"] == 25
    m = json.loads((enc / "results" / "metrics.json").read_text())
    assert m["reduced"] and m["transitions"] == R.PRESETS["smoke"].transitions and len(m["curve"]) == 2
    res = tmp_path / "maze" / "results" / "cpc"
    t1 = json.loads((res / "table1.json").read_text())
    assert t1["repr"] == "cpc" and T.PRESETS["smoke"].tasks[0] in t1["rows"]
    md = (res / "table1.md").read_text()
    assert "paper CPC" in md and "CPC embedding" in md and "REDUCED" in md
    assert "MultiRoom-N2-S4" in json.loads((res / "table2.json").read_text())["rows"]  # zero-shot over 25x25


def test_a_baseline_refuses_the_critics_options():
    with pytest.raises(SystemExit, match="--critic-gate"):
        T.main(["--preset", "smoke", "--repr", "ae", "--critic-gate"])


def test_an_online_baseline_trains_with_the_ddqn(tmp_path):
    T.main(["--preset", "smoke", "--repr", "curl", "--out", str(tmp_path)])
    res = tmp_path / "results" / "curl"
    t1 = json.loads((res / "table1.json").read_text())
    assert t1["repr"] == "curl" and t1["repr_dir"] is None
    md = (res / "table1.md").read_text()
    assert "paper CURL (online)" in md and "trained with the DDQN" in md
    t2 = (res / "table2.md").read_text()
    assert "paper CURL (online)" in t2 and "MultiRoom-N2-S4" in t2
