"""`train_maze --preset smoke` end to end; resume after an interruption equals an uninterrupted run; a
folder of another config is refused; a damaged checkpoint gives a clear error and is left in place."""

import dataclasses
import json
import pathlib

import jax
import numpy as np
import pytest

from experiments import train_maze as T
from experiments.maze_tables import earlier_rows, merged_rows
from vfs_jax.run import CorruptCheckpoint

SMOKE = T.PRESETS["smoke"]
TASK = SMOKE.tasks[0]
row_n = lambda p: p.layouts * p.seeds  # test episodes of a row


@pytest.mark.slow  # CI runs the same end to end over the learned skills (test_train_skills.py)
def test_smoke_preset_end_to_end(tmp_path):
    table1, table2 = T.main(["--preset", "smoke", "--critics", "oracle", "--policies", "oracle",
                             "--out", str(tmp_path)])
    res = tmp_path / "results"
    t1 = json.loads((res / "table1.json").read_text())
    assert t1["preset"] == "smoke" and t1["reduced"] and TASK in t1["rows"]
    assert t1["explore_noop"] is True  # every preset draws a random skill after a no-op (DDQNConfig.explore_noop)
    from experiments.maze_tables import NOOP_EVAL

    assert t1["rows"][TASK][NOOP_EVAL]["n"] == row_n(SMOKE)  # and is also evaluated the way it trained
    row = t1["rows"][TASK]["eps_0.05"]
    assert row["n"] == SMOKE.layouts * SMOKE.seeds and 0.0 <= row["success"] <= 1.0 and 0.0 <= row["spl"] <= 1.0
    zs = json.loads((res / "table2.json").read_text())["rows"]["MultiRoom-N2-S4"]
    assert zs["skills"] == "target" and {"eps_0.05", "eps_0.0"} <= set(zs["all_skills"]) and zs["eps_0.05"]["n"] > 0
    assert "ours, all 13 skills" in (res / "table2.md").read_text()
    assert not (res / "partial").exists()  # finished tables leave no partial copy behind
    md = (res / "table1.md").read_text()
    assert "paper VFS" in md and "REDUCED" in md and TASK in md
    assert (res / f"curve_{TASK}.png").stat().st_size > 1000


def test_resume_equals_an_uninterrupted_run(tmp_path):
    whole = T.TaskRun(SMOKE, TASK, tmp_path / "a", base_seed=0).train()
    first = T.TaskRun(SMOKE, TASK, tmp_path / "b", base_seed=0).train(stop_after=1)  # "killed" after one chunk
    resumed = T.TaskRun(SMOKE, TASK, tmp_path / "b", base_seed=0)
    assert resumed.run.latest() == 1
    resumed.train()
    for a, b in zip(jax.tree.leaves(whole.state), jax.tree.leaves(resumed.state), strict=True):
        np.testing.assert_array_equal(a, b)
    untimed = lambda h: [{k: v for k, v in r.items() if k != "seconds"} for r in h]
    assert untimed(whole.history) == untimed(resumed.history)
    # the training time spans both calls: the chunk before the interruption is counted from its checkpoint
    assert resumed.timed_chunks == SMOKE.chunks and resumed.history[0]["seconds"] == first.history[0]["seconds"] > 0
    assert resumed.train_s == pytest.approx(sum(r["seconds"] for r in resumed.history))


def test_the_stop_rule_ends_training_early_and_a_stopped_run_stays_stopped(tmp_path):
    """With a bar every run meets (0.0) and patience 1, training ends after the first chunk whose evaluation
    counts (smoke: epsilon decays within chunk 1); a new call on the same folder trains nothing more."""
    from vfs_jax.rl.plateau import Plateau

    p = dataclasses.replace(SMOKE, stop=Plateau(0.0, 1))
    run = T.TaskRun(p, TASK, tmp_path, base_seed=0).train()
    assert len(run.history) == 1 < p.chunks and run.plateaued(run.history)
    again = T.TaskRun(p, TASK, tmp_path, base_seed=0).train()
    assert len(again.history) == 1 and again.run.latest() == 1
    assert not T.TaskRun(SMOKE, TASK, tmp_path, base_seed=0).plateaued(run.history)  # smoke: no rule
    by_config = dataclasses.replace(SMOKE, stop=Plateau(0.0, 1, "config"))  # the full preset's scope, one config here
    assert T.TaskRun(by_config, TASK, tmp_path, base_seed=0).plateaued(run.history)
    assert T.PRESETS["full"].stop.scope == "config" and T.PRESETS["cpu"].stop.scope == "all"


def test_other_config_and_corrupt_checkpoint_are_refused(tmp_path):
    T.TaskRun(SMOKE, TASK, tmp_path, base_seed=0).train(stop_after=1)
    with pytest.raises(ValueError, match="different config"):
        T.TaskRun(SMOKE, TASK, tmp_path, base_seed=1)
    ckpt = tmp_path / TASK / "checkpoints" / "1"
    files = [p for p in ckpt.rglob("*") if p.is_file() and p.stat().st_size > 0]
    for p in files:
        p.write_bytes(b"garbage")
    with pytest.raises(CorruptCheckpoint, match="left untouched"):
        T.TaskRun(SMOKE, TASK, tmp_path, base_seed=0).train()
    assert all(p.read_bytes() == b"garbage" for p in files)  # never overwritten


def test_per_task_schedule_overrides_chunks_and_epsilon_only_for_its_tasks():
    from experiments.train_maze import PRESETS

    cpu = PRESETS["cpu"]
    kc = cpu.for_task("KeyCorridorGoal-S3R3")
    assert kc.chunks == 60 and all(c["eps_decay_iters"] == 6000 for c in kc.sweep)
    assert [dict(c, eps_decay_iters=0) for c in kc.sweep] == [dict(c, eps_decay_iters=0) for c in cpu.sweep]
    # the session-24 sweeps' per-task values: ball KeyCorridor-S3R3 gamma 0.9 / target period 100, KC7 period 100
    for t, gamma, period in (("KeyCorridor-S3R3", 0.9, 100), ("KeyCorridor-S6R3", 0.95, 500),
                             ("KeyCorridorGoal-S6R3", 0.95, 100), ("MultiRoom-N10-S4", 0.95, 500)):
        assert [(c["gamma"], c["target_period"]) for c in cpu.for_task(t).sweep] == [(gamma, period)], t
    full = PRESETS["full"]  # the cpu learner and schedule for each run, 4 configs; the same periods, gamma swept
    assert full.ddqn == cpu.ddqn and full.schedule == cpu.schedule and len(full.sweep) == 4
    assert full.stop == dataclasses.replace(cpu.stop, scope="config")  # the sweep ends once one config's seeds hold
    assert full.for_task("KeyCorridorGoal-S6R3").chunks == 40 and {c["lr"] for c in full.sweep} == {2.5e-4, 1e-3}
    for t, period in (("KeyCorridor-S3R3", 100), ("KeyCorridorGoal-S6R3", 100), ("MultiRoom-N6", 500)):
        assert [(c["lr"], c["gamma"], c["target_period"]) for c in full.for_task(t).sweep] == [
            (c["lr"], c["gamma"], period) for c in full.sweep], t
    ball = cpu.for_task("KeyCorridor-S6R3")  # 60 chunks, epsilon over 4,000 iterations (session 25)
    assert ball.chunks == 60 and all(c["eps_decay_iters"] == 4000 for c in ball.sweep)
    for mr in ("MultiRoom-N6", "MultiRoom-N10-S4", "KeyCorridorGoal-S6R3"):
        long = cpu.for_task(mr)
        assert long.chunks == 40 and all(c["eps_decay_iters"] == 4000 for c in long.sweep)
    assert cpu.for_task("MultiRoom-N4-S5") is cpu and cpu.chunks == 20
    # one config x 5 seeds on the CPU (the recorded sweeps' choice); `--sweep gamma` is the 2-config sweep
    assert cpu.seeds == 5 and [c["gamma"] for c in cpu.sweep] == [0.95]
    from experiments.train_maze import SWEEP_CPU

    assert [c["gamma"] for c in SWEEP_CPU] == [0.9, 0.95] and {c["lr"] for c in SWEEP_CPU} == {cpu.sweep[0]["lr"]}


def test_a_call_on_some_tasks_keeps_the_other_rows_of_the_same_kind_of_run(tmp_path):
    from experiments.maze_tables import other_kind, table1_md
    from vfs_jax.run import write_json

    meta = {"preset": "cpu", "critics": "oracle", "policies": "oracle", "critic_gate": False, "skills": None,
            "seeds": 2, "commit": "aaa", "date": "2026-12-01", "command": "python -m experiments.train_maze --x",
            "transfer_source": "KeyCorridorGoal-S6R3"}
    row = {"eps_0.05": {"success": 1.0, "ci95": [0.9, 1.0], "spl": 0.9, "mean_skills": 3.0, "n": 40},
           "eps_0.0": {"success": 1.0, "ci95": [0.9, 1.0], "spl": 0.9, "mean_skills": 3.0, "n": 40}}
    write_json(tmp_path / "table1.json", {**meta, "rows": {"MultiRoom-N2-S4": row, "MultiRoom-N6": row}})
    write_json(tmp_path / "table2.json", {**meta, "rows": {"MultiRoom-N4-S5": row}})
    now = {**meta, "commit": "bbb", "command": "python -m experiments.train_maze --y"}
    t1, t2, _, _ = earlier_rows(tmp_path, now, ("MultiRoom-N6",))
    assert list(t1) == ["MultiRoom-N2-S4"] and t1["MultiRoom-N2-S4"]["run"]["commit"] == "aaa"
    assert list(t2) == ["MultiRoom-N4-S5"]  # its source is not retrained by this call
    assert earlier_rows(tmp_path, now, ("KeyCorridorGoal-S6R3",))[1] == {}  # retrained source: Table 2 redone
    assert earlier_rows(tmp_path, {**now, "seeds": 5}, ("MultiRoom-N6",)) == ({}, {}, {}, {})  # another kind
    assert earlier_rows(tmp_path, {**now, "action_mask": True}, ("MultiRoom-N6",)) == ({}, {}, {}, {})  # ablation
    assert list(earlier_rows(tmp_path, {**now, "action_mask": False}, ("MultiRoom-N6",))[0]) == ["MultiRoom-N2-S4"]
    # the skills folder is one folder however it is spelled
    spelt = {**meta, "critics": "learned", "skills": "runs/skills/cpu"}
    write_json(tmp_path / "table1.json", {**spelt, "rows": {"MultiRoom-N2-S4": row, "MultiRoom-N6": row}})
    absolute = {**now, "critics": "learned", "skills": str(pathlib.Path("runs/skills/cpu").resolve())}
    assert list(earlier_rows(tmp_path, absolute, ("MultiRoom-N6",))[0]) == ["MultiRoom-N2-S4"]
    assert set(other_kind(tmp_path, {**absolute, "skills": "runs/skills/full"})) == {"skills"}
    # the same folder retrained holds other skills: its tables (before the key: no fingerprint) are another kind
    assert set(other_kind(tmp_path, {**absolute, "skills_fingerprint": "f00d"})) == {"skills_fingerprint"}
    # tables of another kind are set aside when the new ones are written, never deleted
    from experiments.maze_tables import write_outputs

    write_outputs(tmp_path, {**absolute, "seeds": 5, "partial": False, "backend": "cpu", "device_kind": "cpu",
                             "reduced": True}, T.PRESETS["smoke"], {}, {}, {}, {})
    kept = list((tmp_path / "replaced").iterdir())
    assert len(kept) == 1 and json.loads((kept[0] / "table1.json").read_text())["rows"].keys() == {
        "MultiRoom-N2-S4", "MultiRoom-N6"}
    assert json.loads((tmp_path / "table1.json").read_text())["seeds"] == 5
    write_json(tmp_path / "table1.json", {**meta, "rows": {"MultiRoom-N2-S4": row, "MultiRoom-N6": row}})
    # a table from before the "seeds" and "critic_gate" keys: its seeds are its rows' episodes / layouts
    legacy = {k: v for k, v in meta.items() if k not in ("seeds", "critic_gate")}
    write_json(tmp_path / "table1.json", {**legacy, "rows": {"MultiRoom-N2-S4": row, "MultiRoom-N6": row}})
    assert list(earlier_rows(tmp_path, {**now, "layouts": 20}, ("MultiRoom-N6",))[0]) == ["MultiRoom-N2-S4"]
    assert earlier_rows(tmp_path, {**now, "seeds": 5, "layouts": 20}, ("MultiRoom-N6",))[0] == {}
    write_json(tmp_path / "table1.json", {**meta, "rows": {"MultiRoom-N2-S4": row, "MultiRoom-N6": row}})
    md = table1_md({**now, "backend": "cpu", "device_kind": "cpu", "reduced": True}, {**t1, "MultiRoom-N6": row},
                   T.PAPER, T.PAPER_COL)
    assert "Rows from earlier calls" in md and "MultiRoom-N2-S4: commit aaa" in md and "MultiRoom-N6:" not in md
    assert "no-op" not in md  # the same exploration rule: nothing to say
    assert ", on " not in md  # no device kept with the earlier row (nor another one): nothing to say
    gpu_row = {**t1["MultiRoom-N2-S4"], "run": {**t1["MultiRoom-N2-S4"]["run"], "device": "gpu NVIDIA H100 80GB HBM3"}}
    md_gpu = table1_md({**now, "backend": "cpu", "device_kind": "cpu", "reduced": True},
                       {"MultiRoom-N2-S4": gpu_row, "MultiRoom-N6": row}, T.PAPER, T.PAPER_COL)
    assert "MultiRoom-N2-S4: commit aaa, 2026-12-01, on gpu NVIDIA H100 80GB HBM3, `python" in md_gpu
    ruled = table1_md({**now, "explore_noop": True, "backend": "cpu", "device_kind": "cpu", "reduced": True},
                      {**t1, "MultiRoom-N6": row}, T.PAPER, T.PAPER_COL)
    assert "`python -m experiments.train_maze --x` (without the random skill after a no-op)" in ruled
    from experiments.maze_tables import NOOP_EVAL, NOOP_HEAD

    assert NOOP_HEAD not in ruled  # no row evaluated with the rule: no column
    both = table1_md({**now, "backend": "cpu", "device_kind": "cpu", "reduced": True},
                     {**t1, "MultiRoom-N6": {**row, NOOP_EVAL: {**row["eps_0.0"], "success": 0.5, "spl": 0.4}}},
                     T.PAPER, T.PAPER_COL)
    assert NOOP_HEAD in both and "| 0.50 [0.90, 1.00] (0.40) |" in both
    assert next(x for x in both.splitlines() if x.startswith("| MultiRoom-N2-S4 ")).endswith("|  |")  # an old row
    from experiments.maze_tables import table2_md

    new = {**row, "skills": "target", "all_skills": {k: {**v, "success": 0.25} for k, v in row.items()},
           "allowed": ["GoTo(door)", "GoTo(goal)", "OpenDoor"]}
    md2 = table2_md({**now, "backend": "cpu", "device_kind": "cpu", "reduced": True},
                    {"MultiRoom-N4-S5": new, "MultiRoom-N10-S4": row}, ("KeyCorridorGoal-S6R3",), T.PAPER)
    assert "here GoTo(door), GoTo(goal), OpenDoor (MultiRoom-N10-S4: an earlier row, with UnlockDoor as well)" in md2
    line = lambda t: next(x for x in md2.splitlines() if x.startswith(f"| {t} "))
    mr4, mr10 = line("MultiRoom-N4-S5"), line("MultiRoom-N10-S4")
    assert "| 1.00 [0.90, 1.00] |" in mr4 and "| 0.25 [0.90, 1.00] |" in mr4
    assert "not measured (an earlier run)" in mr10 and "| 1.00 [0.90, 1.00] |" in mr10  # an old row: all 13 skills
    assert "Per seed" not in md2  # rows without seeds' numbers: no line
    seeded = {**new, "eps_0.0": {**new["eps_0.0"], "per_seed": [1.0, 0.0], "failed_last_skill": {"OpenDoor": 20}}}
    md3 = table2_md({**now, "backend": "cpu", "device_kind": "cpu", "reduced": True}, {"MultiRoom-N4-S5": seeded},
                    ("KeyCorridorGoal-S6R3",), T.PAPER)
    assert "- MultiRoom-N4-S5, eps 0.0: per seed 1.00 / 0.00; failed episodes ended on: OpenDoor 20" in md3


def test_the_header_adds_the_skills_time_of_a_call_that_trained_them():
    from experiments.maze_tables import _header

    meta = {"command": "c", "preset": "cpu", "reduced": True, "backend": "cpu", "device_kind": "cpu", "commit": "a",
            "date": "d", "wall_s": 3600.0, "critics": "learned", "policies": "learned"}
    assert "training the skills" not in _header({**meta, "skills_train_s": None})
    assert ("wall 60.0 min after 10.0 min training the skills in the same call (end to end 70.0 min);"
            in _header({**meta, "skills_train_s": 600.0}))


def test_rows_another_call_wrote_meanwhile_are_kept_at_each_write(tmp_path):
    from vfs_jax.run import write_json

    meta = {"preset": "cpu", "critics": "oracle", "policies": "oracle", "critic_gate": False, "skills": None,
            "seeds": 2, "commit": "aaa", "date": "2026-12-01", "command": "c",
            "transfer_source": "KeyCorridorGoal-S6R3"}
    row = lambda s: {"eps_0.05": {"success": s, "ci95": [0.0, 1.0], "spl": s, "mean_skills": 3.0, "n": 40}}
    mine = {"MultiRoom-N6": row(0.5)}
    # this call started on an empty folder; another call (same kind) then wrote MR2 and Table 2 from the source
    write_json(tmp_path / "table1.json", {**meta, "rows": {"MultiRoom-N2-S4": row(1.0), "MultiRoom-N6": row(0.1)}})
    write_json(tmp_path / "table2.json", {**meta, "rows": {"MultiRoom-N6": row(0.2)}})
    t1, t2, _, _ = merged_rows(tmp_path, meta, ("MultiRoom-N6",), mine, {}, {}, {})
    assert set(t1) == {"MultiRoom-N2-S4", "MultiRoom-N6"} and t1["MultiRoom-N6"]["eps_0.05"]["success"] == 0.5
    assert t2["MultiRoom-N6"]["eps_0.05"]["success"] == 0.2 and t2["MultiRoom-N6"]["hrl_target"]["success"] == 0.5
    # a call that trained the source keeps its own Table 2
    t1, t2, _, _ = merged_rows(tmp_path, meta, ("KeyCorridorGoal-S6R3",), {}, {"MultiRoom-N6": row(0.9)}, {}, {})
    assert t2["MultiRoom-N6"]["eps_0.05"]["success"] == 0.9 and t2["MultiRoom-N6"]["hrl_target"]["success"] == 0.1


@pytest.mark.parametrize("bad", ["20", "a:b", "0:100", "20:1000:3"])
def test_a_bad_schedule_is_refused_before_any_work(bad, capsys):
    from experiments import train_maze

    with pytest.raises(SystemExit, match="--schedule must be CHUNKS:EPS_DECAY"):
        train_maze.main(["--preset", "smoke", "--schedule", bad])


def test_a_sweep_grid_is_the_product_of_its_values_over_the_preset_config():
    base = T.PRESETS["cpu"].sweep
    grid = T.sweep_grid("target_period=100,500; gamma=0.9,0.95", base)
    assert [(c["target_period"], c["gamma"]) for c in grid] == [(100, 0.9), (100, 0.95), (500, 0.9), (500, 0.95)]
    assert all(c["lr"] == base[0]["lr"] and isinstance(c["target_period"], int) for c in grid)
    hp, cfg_of_run = T._hp_grid(grid, 2)  # config-major, seeds inside
    assert hp.target_period.tolist() == [100, 100, 100, 100, 500, 500, 500, 500] and cfg_of_run.tolist() == [
        0, 0, 1, 1, 2, 2, 3, 3]
    # a task's own schedule replaces epsilon's decay unless the sweep varies it
    kc = dataclasses.replace(T.PRESETS["cpu"], sweep=grid).for_task("KeyCorridor-S3R3")
    assert {c["eps_decay_iters"] for c in kc.sweep} == {6000} and len(kc.sweep) == 4
    swept = dataclasses.replace(T.PRESETS["cpu"], sweep=T.sweep_grid("eps_decay_iters=3000,9000", base))
    assert [c["eps_decay_iters"] for c in swept.for_task("KeyCorridor-S3R3").sweep] == [3000, 9000]


def test_the_chosen_config_has_the_best_validation_success_then_spl():
    assert T.choose_config([0.5, 1.0, 0.9], [0.9, 0.1, 0.9]) == 1
    assert T.choose_config([1.0, 1.0, 1.0, 0.2], [0.55, 0.61, 0.61, 0.9]) == 1  # a tie: SPL, then the first


def test_per_task_hparams_apply_to_their_task_only_and_yield_to_a_sweep():
    cpu = T.PRESETS["cpu"]
    p = dataclasses.replace(cpu, task_hp=(("KeyCorridor-S3R3", (("gamma", 0.9), ("target_period", 100))),))
    kc = p.for_task("KeyCorridor-S3R3")
    assert [(c["gamma"], c["target_period"], c["eps_decay_iters"]) for c in kc.sweep] == [(0.9, 100, 6000)]
    assert kc.chunks == 60 and kc.task_hp == () and p.for_task("MultiRoom-N2-S4").sweep == cpu.sweep
    # a sweep over a key keeps its values; a --sweep's keys drop the task's own values for them
    swept = dataclasses.replace(p, sweep=T.sweep_grid("gamma=0.8,0.95", cpu.sweep)).for_task("KeyCorridor-S3R3")
    assert [(c["gamma"], c["target_period"]) for c in swept.sweep] == [(0.8, 100), (0.95, 100)]
    mine = p.without_task_hp({"target_period"}).for_task("KeyCorridor-S3R3")
    assert [(c["gamma"], c["target_period"]) for c in mine.sweep] == [(0.9, cpu.sweep[0]["target_period"])]


@pytest.mark.parametrize("bad, msg", [("tau=1,2", "KEY one of"), ("lr", "KEY one of"),
                                      ("target_period=1.5", "must be ints"), ("lr=", "one or more values"),
                                      ("gamma=0.9,1.5", r"gamma must be in \(0, 1\]")])
def test_a_bad_sweep_is_refused_before_any_work(bad, msg):
    with pytest.raises(SystemExit, match=msg):
        T.main(["--preset", "smoke", "--sweep", bad])


def test_action_mask_ablation_is_labelled_and_refused_without_z():
    from experiments import maze_summary
    from experiments.maze_tables import row_note

    meta = {"critics": "learned", "policies": "learned", "skills": "runs/skills/cpu", "action_mask": True,
            "critic_gate": True, "noop_targets": True, "noop_augment": 0.3}
    assert "Ablation: the policy acts" in row_note(meta) and "Ablation" not in row_note({**meta, "action_mask": False})
    assert maze_summary._label(meta)[0] == "VFS (learned critics, learned policies, ablation: action mask)"
    ungated = {k: v for k, v in meta.items() if not k.startswith(("critic_gate", "noop"))}
    assert maze_summary._label(ungated)[0] == ("VFS (learned critics, learned policies, without the critic gate, "
                                               "ablation: action mask)")
    with pytest.raises(SystemExit, match="--action-mask reads Z"):
        T.main(["--preset", "smoke", "--repr", "raw", "--action-mask"])
    ln = {**meta, "action_mask": False, "layer_norm": True}  # the LayerNorm ablation: its own label, note and kind
    assert maze_summary._label(ln)[0] == "VFS (learned critics, learned policies, ablation: LayerNorm in Q)"
    assert "LayerNorm before each hidden ReLU" in row_note(ln) and "LayerNorm" not in row_note(meta)


def test_another_rmsprop_epsilon_is_a_labelled_variant_of_its_own_kind(tmp_path):
    from experiments import maze_summary
    from experiments.maze_tables import RMS_EPS, other_kind, row_note
    from vfs_jax.rl.ddqn import DDQNConfig
    from vfs_jax.run import write_json

    assert DDQNConfig().rms_eps == RMS_EPS == T.PRESETS["cpu"].ddqn.rms_eps == T.PRESETS["full"].ddqn.rms_eps
    meta = {"repr": "raw", "critics": "learned", "policies": "learned", "critic_gate": True, "noop_targets": True}
    eps = {**meta, "rms_eps": 1e-5}
    assert maze_summary._label(eps)[0].endswith(", variant: RMSProp eps 1e-05)")
    assert "variant" not in maze_summary._label({**meta, "rms_eps": RMS_EPS})[0] == maze_summary._label(meta)[0]
    assert "RMSProp's epsilon is 1e-05 (`--rms-eps`)" in row_note(eps) and "RMSProp" not in row_note(meta)
    write_json(tmp_path / "table1.json", {"preset": "cpu", **meta, "rows": {}})  # a table from before the key
    assert other_kind(tmp_path, {"preset": "cpu", **meta, "rms_eps": RMS_EPS}) == {}
    assert set(other_kind(tmp_path, {"preset": "cpu", **eps})) == {"rms_eps"}
    with pytest.raises(SystemExit, match="--rms-eps must be > 0, got 0.0"):
        T.main(["--preset", "smoke", "--rms-eps", "0"])
    with pytest.raises(ValueError, match="DDQNConfig.rms_eps must be > 0"):
        DDQNConfig(rms_eps=-1.0)


def test_standardize_codes_is_refused_without_an_offline_encoder_or_its_stats(tmp_path):
    from vfs_jax.repr import baselines as B

    with pytest.raises(SystemExit, match="--standardize-codes applies to an offline encoder"):
        T.main(["--preset", "smoke", "--repr", "vae", "--standardize-codes"])
    obj = B.make("cpc", dim=13, size=7)
    B.save_encoder(tmp_path, "cpc", obj.embed, obj.init(jax.random.PRNGKey(0))["encoder"])  # no stats
    with pytest.raises(SystemExit, match="holds no code stats"):
        T.main(["--preset", "smoke", "--repr", "cpc", "--repr-dir", str(tmp_path), "--standardize-codes",
                "--out", str(tmp_path / "runs")])


def test_noop_targets_are_the_default_with_the_gate_and_other_choices_are_labelled_kept_apart_or_refused(tmp_path):
    from experiments import maze_summary
    from experiments.maze_tables import noop_defaults, other_kind, row_note
    from vfs_jax.run import write_json

    opts = lambda gate=True, targets=None, augment=None, achieved=False, up=0.0: T.noop_options(
        gate, targets, augment, achieved, up)
    assert opts() == {"noop_targets": True, "noop_achieved": False, "noop_augment": 0.3, "noop_augment_up": 0.0}
    assert opts(gate=False) == noop_defaults(False) == {"noop_targets": False, "noop_achieved": False,
                                                         "noop_augment": 0.0, "noop_augment_up": 0.0}
    assert opts(targets=False)["noop_augment"] == 0.0 and opts(augment=0.0)["noop_targets"]
    assert T.noop_tags(True, opts()) == () and T.noop_tags(False, opts(gate=False)) == ()  # the default folder
    assert T.noop_tags(True, opts(targets=False)) == ("no-noop-targets",)
    assert T.noop_tags(True, opts(augment=0.6, achieved=True, up=0.5)) == ("achieved", "aug0.6", "up0.5")
    assert T.noop_tags(True, opts(augment=0.0)) == ("aug0",)
    meta = {"critics": "learned", "policies": "learned", "skills": "runs/skills/cpu", "critic_gate": True,
            "noop_targets": True, "noop_augment": 0.3}
    assert "the default with the gate" in row_note(meta) and "redrawn below its gate" in row_note(meta)
    assert "Without the no-op targets" in row_note({**meta, "noop_targets": False, "noop_augment": 0.0})
    label = lambda **kw: maze_summary._label({**meta, **kw})[0]
    assert label() == "VFS (learned critics, learned policies)"
    assert label(noop_targets=False) == "VFS (learned critics, learned policies, without no-op targets)"
    assert label(noop_augment=0.5).endswith(", variant: no-op targets augmented 0.5)")
    assert label(noop_augment=0.0).endswith(", variant: no-op targets not augmented)")
    assert "already achieved get the same targets" in row_note({**meta, "noop_achieved": True})
    with pytest.raises(SystemExit, match="--noop-targets needs the critic gate"):
        T.main(["--preset", "smoke", "--noop-targets", "--no-critic-gate"])
    with pytest.raises(SystemExit, match="--noop-targets needs the critic gate"):
        T.main(["--preset", "smoke", "--repr", "vfs+vae", "--no-critic-gate", "--noop-targets"])
    with pytest.raises(SystemExit, match="--noop-augment redraws the Z"):  # an online encoder's replay: no Z
        T.main(["--preset", "smoke", "--repr", "vfs+vae", "--noop-augment", "0.5"])
    # a baseline's default: the no-op targets, not augmented (its gate reads the critics apart)
    assert T.noop_options(True, None, None, False, 0.0, input_has_z=False)["noop_augment"] == 0.0
    assert T.noop_tags(True, T.noop_options(True, None, None, False, 0.0, False), False) == ()
    write_json(tmp_path / "table1.json", {"preset": "cpu", "rows": {}})  # tables from before the targets stay apart
    assert "noop_targets" in other_kind(tmp_path, {"preset": "cpu", "noop_targets": True})
    with pytest.raises(SystemExit, match="--noop-achieved needs the no-op targets"):
        T.main(["--preset", "smoke", "--no-noop-targets", "--noop-achieved"])
    for bad in (["--no-noop-targets", "--noop-augment", "0.5"], ["--noop-augment", "1.5"]):
        with pytest.raises(SystemExit, match="--noop-augment needs the no-op targets"):
            T.main(["--preset", "smoke", *bad])
    with pytest.raises(SystemExit, match="--noop-augment-up needs --noop-augment > 0"):
        T.main(["--preset", "smoke", "--noop-augment", "0", "--noop-augment-up", "0.5"])


def test_the_default_is_the_learned_vfs_gated_by_its_critics():
    """No --critics / --critic-gate: learned critics, gated, wherever Z(s) is read or learned skills run, so a
    baseline runs the same gated skills as VFS (its gate reads the critics apart, its folder says so); with the
    oracle skills a baseline keeps their own initiation. A baseline's learned critics without the gate are refused."""
    from experiments.maze_reprs import Repr

    assert T.skill_defaults(Repr("vfs"), None, None) == ("learned", True)
    assert T.skill_defaults(Repr("vfs"), "oracle", None) == ("oracle", False)
    assert T.skill_defaults(Repr("vfs"), None, False) == ("learned", False)  # --no-critic-gate
    assert T.skill_defaults(Repr("raw"), None, None) == ("learned", True)
    assert T.skill_defaults(Repr("raw"), None, None, "oracle") == ("oracle", False)
    assert T.skill_defaults(Repr("vfs+ae"), None, None) == ("learned", True)
    assert T.skill_defaults(Repr("vfs+vae"), None, None) == ("learned", True)
    assert [Repr(r).input_has_z for r in ("vfs", "vfs+ae", "vfs+vae", "ae", "raw")] == [True, True, False, False, False]
    assert Repr("ae").sub("learned", "learned") == "ae_learned"  # the gated row's own folder
    assert Repr("ae").sub("oracle", "learned") == "ae_learned-policies"  # the rows before session 36, ungated
    with pytest.raises(SystemExit, match="--critics learned is read by the critic gate only"):
        T.main(["--preset", "smoke", "--repr", "ae", "--no-critic-gate"])


def test_release_compiled_unmaps_the_programs_it_drops():
    """Between tasks `train_maze` drops every compiled program: XLA:CPU maps each executable's code, and the
    whole cpu preset in one process once hit the kernel's map limit. Checked in a child process, so this worker's
    caches stay."""
    import subprocess
    import sys

    code = """
import jax, jax.numpy as jnp
from experiments import train_maze as T
n = lambda: sum(1 for _ in open('/proc/self/maps'))
fs = [jax.jit(lambda x, i=i: jnp.sin(x * i).sum()) for i in range(100)]
[f(jnp.ones(4)).block_until_ready() for f in fs]
before = n()
T.release_compiled()
after = n()
assert T._compiled.cache_info().currsize == 0
assert after < before - 150, (before, after)
print(before, after)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env={**__import__("os").environ, "JAX_PLATFORMS": "cpu"})
    assert out.returncode == 0, out.stderr[-2000:]
