"""`train_manip_critics --preset smoke` end to end (collects its tiny dataset), resume, refusals."""

import json

import pytest

from experiments import train_manip_critics as T

pytestmark = pytest.mark.xdist_group("manip_collect")


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    root = tmp_path_factory.mktemp("manip_critics")
    args = ["--preset", "smoke", "--data", str(root / "data"), "--out", str(root / "out")]
    return root, args, T.main(args)


def test_smoke_writes_metrics_and_calibration(smoke):
    root, _, payload = smoke
    res = root / "out" / "image" / "results"
    m = json.loads((res / "metrics.json").read_text())
    assert m["preset"] == "smoke" and m["reduced"] and len(m["history"]) == 2
    assert set(m["held_out"]) >= {"mae_absent", "mae_held", "mae_to_move", "holds_f1"}
    assert m["held_out"]["n"]["absent"] > 0 and m["bytes_per_transition"] > 64 * 64 * 3
    assert (res / "calibration.png").stat().st_size > 0 and payload["held_out"] == m["held_out"]


def test_rerun_resumes_without_training_again(smoke):
    _, args, payload = smoke
    again = T.main(args)
    assert [h["loss"] for h in again["history"]] == [h["loss"] for h in payload["history"]]
    assert again["held_out"] == payload["held_out"]


def test_data_of_another_task_is_refused(smoke):
    _, args, _ = smoke
    with pytest.raises(SystemExit, match="holds shards of Tabletop-O5, not of --task Tabletop-O10"):
        T.main(args + ["--task", "Tabletop-O10"])
