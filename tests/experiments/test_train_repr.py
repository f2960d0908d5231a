"""Every maze baseline end to end at the smoke preset (issue 17): `train_maze --repr X --preset smoke`, the
offline encoders (AE, CPC) trained first by `train_repr` (smoke), the online ones (Raw, VAE, CURL) with the
DDQN; the same DDQN and skills. The tables show the paper's row for that baseline beside ours, and the
zero-shot rows run the 7x7-trained policy on a 25x25 MultiRoom. (The VFS + X combinations are tested by
their parts: `tests/repr/test_online.py` trains one under the DDQN, `test_maze_reprs.py` builds each.)

Each run is compile-bound (~85-140 s on 2 cores). CI runs one offline (CPC) baseline end to end here, on the
oracle skills, its codes standardized (`--standardize-codes`), and one online (CURL: auxiliary loss and
augmentation) over the learned skills it is gated by (tests/experiments/test_train_skills.py); AE, Raw, VAE and
CURL here, whose losses and updates are tested on their own in tests/repr, run end to end under `make test-slow`."""

import json

import pytest

from experiments import train_maze as T
from experiments import train_repr as R
from experiments.maze_reprs import BASELINES, PAPER_NAMES
from tests.marks import ci_cases

CI_E2E = ("cpc",)  # CURL runs end to end in CI over the learned, gated skills (test_train_skills.py)


@pytest.mark.parametrize("rep", ci_cases(BASELINES, CI_E2E))
def test_every_baseline_trains_and_runs_under_the_ddqn(tmp_path, rep):
    enc = tmp_path / "enc"
    args = ["--preset", "smoke", "--repr", rep, "--policies", "oracle", "--out", str(tmp_path / "maze")]
    std = rep == "cpc"  # CI's offline run reads its codes standardized: the stats train_repr wrote, end to end
    T.main(args + (["--repr-dir", str(enc)] if rep in ("ae", "cpc") else []) + (["--standardize-codes"] if std else []))
    res = tmp_path / "maze" / "results" / (rep + ("_std" if std else ""))
    t1 = json.loads((res / "table1.json").read_text())
    assert t1["repr"] == rep and t1["repr_dim"] == 13 and T.PRESETS["smoke"].tasks[0] in t1["rows"]
    assert t1["repr_standardize"] == std
    md = (res / "table1.md").read_text()
    assert f"paper {PAPER_NAMES[rep]}" in md and "REDUCED" in md
    t2 = json.loads((res / "table2.json").read_text())
    assert "MultiRoom-N2-S4" in t2["rows"]
    if rep in ("ae", "cpc"):
        info = json.loads((enc / "encoder.json").read_text())
        assert info["method"] == rep and info["dim"] == 13 and info["size"] == 25 and len(info["code_std"]) == 13
        m = json.loads((enc / "results" / "metrics.json").read_text())
        assert m["reduced"] and m["transitions"] == R.PRESETS["smoke"].transitions and len(m["curve"]) == 2
        assert t1["repr_dir"] == str(enc) and "trained offline" in md
    else:
        assert t1["repr_dir"] is None and "trained with the DDQN" in md


def test_train_repr_refuses_cpc_negatives_for_another_method():
    with pytest.raises(SystemExit, match="--cpc-negatives applies to --method cpc"):
        R.main(["--method", "ae", "--preset", "smoke", "--cpc-negatives", "batch+present"])


def test_a_baseline_refuses_the_critics_options_it_cannot_use():
    with pytest.raises(SystemExit, match="--critics learned is read by the critic gate only"):
        T.main(["--preset", "smoke", "--repr", "ae", "--critics", "learned", "--no-critic-gate"])
    with pytest.raises(SystemExit, match="--action-mask reads Z"):
        T.main(["--preset", "smoke", "--repr", "vfs+raw", "--action-mask"])
    with pytest.raises(SystemExit, match="--repr-dim must be >= 1"):
        T.main(["--preset", "smoke", "--repr", "ae", "--repr-dim", "0"])
