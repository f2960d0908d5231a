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
    assert m["held_out"]["keypoints"]["objects_present"] > 0 and m["held_out"]["keypoints"]["keypoint_px_mean"] >= 0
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


def test_keypoint_errors_on_a_hand_case():
    """Keypoints 2 px off for one object and exact for another, one present object read absent, one absent read
    present: the diagnostics say so."""
    import dataclasses

    import jax.numpy as jnp
    import numpy as np

    from vfs_jax.rl.value_regression import Dataset

    @dataclasses.dataclass(frozen=True)
    class Fake:
        head: str = "keypoints"
        image_size: int = 64

        def keypoints(self, params, obs):
            pos = jnp.zeros(obs.shape + (3, 2)).at[..., 0, 0].set(2 * 2 / 63)  # object 0: 2 px down
            logit = jnp.broadcast_to(jnp.asarray([1.0, -1.0, 1.0]), obs.shape + (3,))
            return pos, logit

    where = np.zeros((4, 3, 3), np.float32)
    where[..., 2] = [1, 1, 0]  # objects 0, 1 present, 2 absent
    data = Dataset(jnp.zeros(4), jnp.zeros((4, 1)), jnp.zeros((4, 1)), jnp.asarray(where))
    k = T.keypoint_errors(Fake(), None, data, batch=3)
    assert k["objects_present"] == 8
    np.testing.assert_allclose([k["keypoint_px_mean"], k["keypoint_px_over_2"]], [1.0, 0.0], atol=1e-5)
    assert k["present_read_absent"] == 0.5 and k["absent_read_present"] == 1.0
    assert T.keypoint_errors(dataclasses.replace(Fake(), head="dense"), None, data) is None
    where[..., 2] = 1  # every object on the table (O10): nothing to read present the wrong way, and no NaN
    full = T.keypoint_errors(Fake(), None, Dataset(jnp.zeros(4), jnp.zeros((4, 1)), jnp.zeros((4, 1)),
                                                   jnp.asarray(where)), batch=3)
    assert full["absent_read_present"] is None and full["present_read_absent"] == 1 / 3


def test_chunks_override_lengthens_the_fit_and_its_decay(smoke):
    root, _, _ = smoke
    args = ["--preset", "smoke", "--data", str(root / "data"), "--out", str(root / "out3"), "--chunks", "3"]
    payload = T.main(args)
    assert len(payload["history"]) == 3
    assert payload["config"]["chunks"] == 3 and payload["config"]["fit"]["decay_steps"] == 3 * 5
    with pytest.raises(SystemExit, match="--chunks must be >= 1"):
        T.main(args[:-1] + ["0"])
