"""`experiments.maze_summary`: rows from several results folders, each beside the paper's number."""

import json

from experiments import maze_summary as S
from experiments import runinfo


def _row(success, spl):
    return {"eps_0.05": {"success": success, "spl": spl}}


def _write(folder, meta, rows, t2=None, sweeps=None):
    folder.mkdir(parents=True)
    (folder / "table1.json").write_text(json.dumps({**meta, "rows": rows}))
    if t2 is not None:
        (folder / "table2.json").write_text(json.dumps({"rows": t2}))
    if sweeps is not None:
        (folder / "sweep.json").write_text(json.dumps({"sweeps": sweeps}))


def test_summary_puts_each_row_beside_the_papers(tmp_path):
    res = tmp_path / "maze"
    zs = {**_row(0.9, 0.8), "skills": "target", "all_skills": _row(0.4, 0.3)}  # the paper's protocol and all 13
    _write(res, {"critics": "oracle", "policies": "oracle"}, {"MultiRoom-N2-S4": _row(1.0, 0.98)},
           t2={"MultiRoom-N4-S5": zs})
    _write(res / "ae" / "partial", {"repr": "ae", "repr_dim": 13, "critics": "oracle", "policies": "oracle"},
           {"MultiRoom-N4-S5": _row(0.25, 0.2), "KeyCorridorGoal-S6R3": _row(0.5, 0.4)},
           t2={"MultiRoom-N10-S4": _row(0.1, 0.05)},
           sweeps={"MultiRoom-N4-S5": {"configs": [{"lr": 1e-3, "gamma": 0.9, "eps_decay_iters": 1000,
                                                    "target_period": 500}], "validation_success": [0.3],
                                       "chosen": 0}})
    _write(res / "vae_26", {"repr": "vae", "repr_dim": 26, "critics": "oracle", "policies": "oracle"},
           {"MultiRoom-N10-S4": _row(0.6, 0.5)})
    _write(res / "learned" / "old", {"critics": "learned", "policies": "learned"}, {"MultiRoom-N2-S4": _row(0, 0)})
    md = S.summary_md(S.collect(res), runinfo.paper_tables())
    assert "| VFS (oracle) | 1.00 (0.98) | (0.92) |" in md  # Table 1 MR2, paper 0.98; MR4 not run
    assert "| AE (oracle policies) | (0.70) | 0.25 (0.64) |" in md
    assert "0.50 (0.33)" in md  # AE's KC7 cell takes the goal-square KeyCorridor-S6R3
    assert "| AE (oracle policies) | (0.41) | 0.10+ (0.23) |" in md  # Table 2, zero-shot, an all-skills row (+)
    assert "| VFS (oracle) | 0.90 (0.87) | (0.67) |" in md  # the target's skills only, as in the paper
    assert "| VAE (2x) (oracle policies) | 0.60 (0.61) | (0.51) |" in md  # the size ablation
    assert "(0.001, 0.9, 1000, 500): 0.30*" in md
    assert "learned critics" not in md  # deeper folders (older runs) are not read


def test_a_labels_newest_tables_come_first_and_replaced_tables_fill_its_row(tmp_path):
    """Two folders of one label: the newer date wins a task both hold; a newer run's `replaced/` tables (the
    learner before the no-op targets here) make their own row, and a folder that adds no task is not a source."""
    res = tmp_path / "maze"
    gate = {"critics": "learned", "policies": "learned", "critic_gate": True}
    new = {**gate, "noop_targets": True, "noop_augment": 0.3}
    _write(res, {"critics": "oracle", "policies": "oracle", "date": "2026-12-01"}, {})
    _write(res / "learned", {**new, "date": "2026-12-24"}, {"MultiRoom-N2-S4": _row(1.0, 0.98)})
    _write(res / "a_older", {**new, "date": "2026-12-20"},
           {"MultiRoom-N2-S4": _row(0.5, 0.5), "MultiRoom-N4-S5": _row(0.7, 0.6)})
    _write(res / "z_same", {**new, "date": "2026-12-10"}, {"MultiRoom-N2-S4": _row(0.1, 0.1)})
    _write(res / "learned" / "replaced" / "abc-0", {**gate, "date": "2026-12-23"}, {"MultiRoom-N2-S4": _row(0.9, 0.9)})
    rows = S.collect(res)
    ours = rows["VFS (learned critics, learned policies)"]
    assert ours["table1"]["MultiRoom-N2-S4"]["eps_0.05"]["success"] == 1.0  # the newest
    assert ours["table1"]["MultiRoom-N4-S5"]["eps_0.05"]["success"] == 0.7  # filled from the older folder
    assert [s.split("/")[-1] for s in ours["sources"]] == ["learned", "a_older"]  # z_same adds nothing
    old = rows["VFS (learned critics, learned policies, without no-op targets)"]
    assert old["table1"]["MultiRoom-N2-S4"]["eps_0.05"]["success"] == 0.9


def test_a_baselines_gated_rows_and_its_ungated_ones_are_labelled_apart(tmp_path):
    """Since session 36 a baseline runs the same gated skills as VFS (the gate reads the critics apart, no-op targets
    not augmented: its default, so no variant label); its earlier rows, ungated, read "without the critic gate"."""
    res = tmp_path / "maze"
    _write(res, {"critics": "oracle", "policies": "oracle"}, {})
    gated = {"repr": "ae", "repr_dim": 13, "critics": "learned", "policies": "learned", "critic_gate": True,
             "noop_targets": True, "noop_augment": 0.0}
    _write(res / "ae_learned", gated, {"MultiRoom-N2-S4": {**_row(0.7, 0.6), "eps_0.0_after_noop": {
        "success": 0.9, "spl": 0.3}}})
    _write(res / "ae_learned-policies", {"repr": "ae", "repr_dim": 13, "critics": "oracle", "policies": "learned"},
           {"MultiRoom-N2-S4": _row(0.0, 0.0)})
    _write(res / "vfs_vae_learned", {"repr": "vfs+vae", "critics": "learned", "policies": "learned",
                                     "critic_gate": False}, {"MultiRoom-N4-S5": _row(0.0, 0.0)})
    rows = S.collect(res)
    assert set(rows) >= {"AE (learned policies, gated by the learned critics)",
                         "AE (learned policies, without the critic gate)",
                         "VFS + VAE (learned critics, learned policies, without the critic gate)"}
    assert rows["AE (learned policies, gated by the learned critics)"]["table1"]["MultiRoom-N2-S4"]["eps_0.05"][
        "success"] == 0.7
    md = S.summary_md(rows, runinfo.paper_tables())
    greedy = md.split("## Table 1, greedy with a random skill after a no-op")[1].split("##")[0]
    assert "| AE (learned policies, gated by the learned critics) | 0.90 (0.70) |" in greedy
    assert "without the critic gate" not in greedy  # a row without that column is not listed there
    assert "| AE (learned policies, gated by the learned critics) | 0.70 (0.70) |" in md  # Table 1 at eps 0.05
