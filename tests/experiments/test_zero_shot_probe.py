"""`experiments.zero_shot_probe` on a smoke-trained source: without the mask its per-seed numbers are the
Table 2 cells of the same checkpoint, and every failed greedy episode it reports names the no-op it repeated."""

import numpy as np
import pytest

from experiments import train_maze as T
from experiments import zero_shot_probe as P

SMOKE = T.PRESETS["smoke"]
SOURCE, TARGET = SMOKE.transfer[0], SMOKE.transfer[1][0]


def test_the_probe_matches_table2_and_names_the_repeated_no_op(tmp_path):
    tr = T.TaskRun(SMOKE, SOURCE, tmp_path, base_seed=0).train()
    out = P.main([str(tmp_path), "--source", SOURCE, "--targets", TARGET, "--json", str(tmp_path / "probe.json")])
    row = out["targets"][TARGET]
    assert out["chunks_trained"] == SMOKE.chunks and (tmp_path / "probe.json").exists()
    for eps in (0.05, 0.0):
        cell = tr.evaluate(TARGET, 0, eps, "target")
        assert len(row[f"no_mask_eps_{eps}"]) == SMOKE.seeds
        assert np.mean(row[f"no_mask_eps_{eps}"]) == pytest.approx(cell["success"])
        assert row[f"no_mask_eps_{eps}"] == pytest.approx(cell["per_seed"], abs=1e-3)
        assert all(0.0 <= x <= 1.0 for x in row[f"mask_eps_{eps}"])
    assert "greedy_failures_mask" in row
    g = row["greedy_failures"]
    if g["failed_with_noop"]:
        assert sum(g["first_noop_skill"].values()) == g["failed_with_noop"]
        assert 0.0 < g["pattern_share_of_failures"] <= 1.0 and 0.0 <= g["pattern_in_source_replay"] <= 1.0


def test_a_folder_without_the_source_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="no trained KeyCorridorGoal-S6R3"):
        P.main([str(tmp_path)])
    with pytest.raises(SystemExit, match="unknown"):
        (tmp_path / "KeyCorridorGoal-S6R3").mkdir()
        (tmp_path / "KeyCorridorGoal-S6R3" / "config.json").write_text("{}")
        P.main([str(tmp_path), "--targets", "Nowhere"])
