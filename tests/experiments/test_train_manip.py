"""`train_manip --preset smoke` end to end on O5: data, critics, the VAE / CPC encoders, five models, Table 3;
random shooting for every method, then CEM and MPPI for VFS in a rerun that reuses the rest."""

import json

import numpy as np
import pytest

from experiments import train_manip as T

pytestmark = pytest.mark.xdist_group("manip_collect")


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    root = tmp_path_factory.mktemp("train_manip")
    args = ["--preset", "smoke", "--tasks", "Tabletop-O5", "--out", str(root / "out"), "--results", str(root / "res")]
    return root, args, T.main(args + ["--planners", "random"])


def test_smoke_writes_table3_and_figures(smoke):
    root, _, payload = smoke
    res = root / "res"
    table = json.loads((res / "table3.json").read_text())
    assert table["preset"] == "smoke" and table["reduced"]
    runs = {(r["method"], r["planner"]) for r in table["rows"]}
    assert runs == {(m, "random") for m in T.manip_methods.METHODS}
    assert set(T.manip_methods.METHODS) == {"VFS", "Oracle State", "Raw Image", "VAE", "CPC"}
    for r in table["rows"]:
        assert 0 <= r["success"] <= 1 and r["n"] == 3 and r["ci95"][0] <= r["success"] <= r["ci95"][1]
    info = table["tasks"]["Tabletop-O5"]
    assert info["episodes"] == 3 and info["budget"] == 2 * info["horizon"]
    for name, m in info["models"].items():
        assert m["history"][-1]["loss"] < m["history"][0]["loss"] * 1.5, name
    assert set(info["encoders"]) == {"VAE", "CPC"}  # the 100-d image encoders, trained first
    for name, h in info["encoders"].items():
        assert len(h) == 2 and all(np.isfinite(e["loss"]) for e in h), name
    md = (res / "table3.md").read_text()
    assert "SMOKE" in md and "| VFS | random, cost final |" in md
    assert "1.00" in md  # the paper's VFS O5 number beside ours
    assert f"Models trained on {info['models']['VFS']['train_transitions']:,} transitions." in md
    for png in ("value_trace_Tabletop-O5.png", "tsne_Tabletop-O5.png"):
        assert (res / png).stat().st_size > 1000
    assert payload["rows"] == table["rows"]


def test_rerun_reuses_data_critics_and_models(smoke):
    root, args, payload = smoke
    data = str(root / "out" / "Tabletop-O5" / "data")  # the first run's shards, named (--data)
    again = T.main(args + ["--methods", "VFS,VFS exact", "--planners", "cem,mppi", "--data", data])
    first = payload["tasks"]["Tabletop-O5"]
    assert again["tasks"]["Tabletop-O5"]["models"]["VFS"]["history"] == first["models"]["VFS"]["history"]
    assert again["tasks"]["Tabletop-O5"]["critics_held_out"] == first["critics_held_out"]
    new = [r for r in again["rows"] if r["planner"] != "random"]
    assert {(r["method"], r["planner"]) for r in new} == {(m, k) for m in ("VFS", "VFS exact") for k in ("cem", "mppi")}
    exact = again["tasks"]["Tabletop-O5"]["models"]["VFS exact"]  # the ablation: Z from the closed form
    assert exact["history"][-1]["loss"] < exact["history"][0]["loss"] * 1.5
    for r in new:
        assert 0 <= r["success"] <= 1 and r["n"] == 3 and r["ci95"][0] <= r["success"] <= r["ci95"][1]
    # the first run's rows are kept beside the new ones, in the JSON and the markdown
    assert [r for r in again["rows"] if r["planner"] == "random"] == payload["rows"]
    md = (root / "res" / "table3.md").read_text()
    assert "| VFS | cem, cost final |" in md
    calls = {r["run"]["command"] for r in again["rows"]}  # every row names the call that measured it
    assert len(calls) == 2 and "Rows by the call that measured them" in md


@pytest.mark.slow  # CI runs other planners as rows of their own in the rerun test above; ~45 s
def test_another_planner_budget_is_a_row_of_its_own(smoke):
    root, args, payload = smoke
    data = str(root / "out" / "Tabletop-O5" / "data")
    again = T.main(args + ["--methods", "VFS", "--planners", "cem", "--candidates", "6", "--rounds", "3",
                           "--data", data])
    new = [r for r in again["rows"] if r.get("budget_label")]
    assert [(r["planner"], r["candidates"], r["rounds"], r["budget_label"]) for r in new] == [
        ("cem", 6, 3, " K=6 x 3 rounds")]
    # the preset's rows stay (random shooting at K = 8 is not replaced by this call)
    assert [r for r in again["rows"] if r["planner"] == "random"] == payload["rows"]
    md = (root / "res" / "table3.md").read_text()
    assert "| VFS | cem K=6 x 3 rounds, cost final |" in md
    preset = T.PRESETS["smoke"]
    label = lambda cfg, p=preset: T.budget_label(cfg, p, preset)
    assert label(T.PlannerConfig("random", candidates=8)) == ""
    assert label(T.PlannerConfig("mppi", candidates=8, iterations=2)) == ""
    assert label(T.PlannerConfig("random", candidates=20)) == " K=20"
    longer = T.dataclasses.replace(preset, model_chunks=5)
    assert label(T.PlannerConfig("cem", candidates=8, iterations=2), longer) == " model 5 chunks"
    unrolled = T.dataclasses.replace(preset, model=T.dataclasses.replace(preset.model, unroll=2))
    assert label(T.PlannerConfig("random", candidates=8), unrolled) == " unroll 2"
    with pytest.raises(SystemExit):
        T.main(args + ["--unroll", "0"])
    # the "held" score plans with the same model (no fit of its own) and gives rows of their own
    held = T.main(args + ["--methods", "VFS", "--planners", "random", "--score", "held", "--data", data])
    new = [r for r in held["rows"] if r.get("score") == "held"]
    assert [(r["method"], r["budget_label"]) for r in new] == [("VFS", " score held")]
    assert held["tasks"]["Tabletop-O5"]["models"]["VFS"]["history"] == payload["tasks"]["Tabletop-O5"]["models"]["VFS"][
        "history"]
    assert [r for r in held["rows"] if r["planner"] == "random" and not r.get("budget_label")] == payload["rows"]
    md = (root / "res" / "table3.md").read_text()
    assert "| VFS | random score held, cost final |" in md and "`score held`: the score counts only" in md


@pytest.mark.slow  # two more model fits (~45 s on 2 cores); the labels they get are checked in CI above
def test_a_longer_or_unrolled_model_fit_is_a_folder_and_row_of_its_own(smoke):
    root, args, payload = smoke
    data = str(root / "out" / "Tabletop-O5" / "data")
    preset = T.PRESETS["smoke"]
    longer = T.main(args + ["--methods", "VFS", "--planners", "random", "--model-chunks", "3", "--data", data])
    assert len(longer["tasks"]["Tabletop-O5"]["models"]["VFS"]["history"]) == 3  # a fit of its own, not resumed
    assert [r["budget_label"] for r in longer["rows"] if r.get("model_chunks") == 3] == [" model 3 chunks"]
    assert len([d for d in (root / "out" / "Tabletop-O5" / "models").iterdir() if d.name.startswith("VFS-")]) == 2
    assert "| VFS | random model 3 chunks, cost final |" in (root / "res" / "table3.md").read_text()
    # a model fitted on its own 2-skill rollouts (--unroll): a folder and a row of its own, the held-out rollout
    # error reported per step of the planning horizon for it and for the one-step fit
    unrolled = T.main(args + ["--methods", "VFS", "--planners", "random", "--unroll", "2", "--data", data])
    m = unrolled["tasks"]["Tabletop-O5"]["models"]["VFS"]
    assert m["unroll"] == 2 and len(m["history"]) == preset.fit_chunks
    horizon = unrolled["tasks"]["Tabletop-O5"]["horizon"]
    assert len(m["held_out"]["rollout_mse"]) == horizon and all(v >= 0 for v in m["held_out"]["rollout_mse"])
    assert len(payload["tasks"]["Tabletop-O5"]["models"]["VFS"]["held_out"]["rollout_mse"]) == horizon
    assert [r["budget_label"] for r in unrolled["rows"] if r.get("unroll") == 2] == [" unroll 2"]
    assert any(d.name.endswith("-u2") for d in (root / "out" / "Tabletop-O5" / "models").iterdir())


def test_held_score_reads_only_the_goals_held_relations():
    M = T.manip_methods
    goal = T.jnp.array([1.0, 0.75, 0.0, 0.95])  # held, movable, absent, held
    x = T.jnp.array([[1.0, 0.0, 1.0, 0.95],  # every held one reached: the rest is not asked for
                     [0.75, 0.75, 0.0, 0.75]])  # two held ones missed
    np.testing.assert_allclose(np.asarray(M.held_distance(x, goal)), [0.0, 0.0625 + 0.04], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(M.squared_distance(x, goal)), [0.5625 + 1.0, 0.0625 + 0.04], rtol=1e-6)
    exact = M.make("VFS exact")
    assert M.scored(exact, "mse") is exact and M.scored(exact, "held").score is M.held_distance
    assert hash(M.scored(exact, "held")) == hash(exact)  # one compiled observation for both scores
    with pytest.raises(ValueError, match="applies to VFS, VFS exact, VFS gated, not 'Oracle State'"):
        M.scored(M.make("Oracle State"), "held")
    with pytest.raises(ValueError, match="score must be one of"):
        M.scored(exact, "l1")


def test_the_failure_probe_reruns_the_evaluation(smoke, tmp_path):
    from experiments import probe_manip_mpc as P

    root, _, payload = smoke
    res = P.main(["--preset", "smoke", "--task", "Tabletop-O5", "--planner", "random", "--cost", "final",
                  "--out", str(root / "out"), "--data", str(root / "out" / "Tabletop-O5" / "data"),
                  "--json", str(tmp_path / "f.json")])
    row = [r for r in payload["rows"] if r["method"] == "VFS" and r["planner"] == "random"][0]
    assert res["success"] == row["success"] and res["episodes"] == row["n"]  # the same episodes as Table 3's
    assert len(res["failures"]) == round((1 - res["success"]) * res["episodes"])
    assert sum(res["readings"].values()) == len(res["failures"])
    for f in res["failures"]:
        assert len(f["skills"]) == len(f["skills_ok"]) == len(f["dist_to_goal_z"]) == len(f["model_error"])
        held, req = map(int, f["relations_held"].split("/"))
        assert held < req  # a failure leaves a required relation unmet
    saved = json.loads((tmp_path / "f.json").read_text())
    assert saved["readings"] == res["readings"] and saved["command"].startswith("python -m experiments.probe_manip_mpc")


def test_bad_arguments_name_the_allowed_values(capsys):
    with pytest.raises(SystemExit):
        T.main(["--preset", "smoke", "--methods", "PCA"])
    assert "allowed: VFS, Oracle State, Raw Image, VAE, CPC" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        T.main(["--preset", "smoke", "--data", "x", "--tasks", "Tabletop-O5,Tabletop-O10"])
    assert "--data names one task's shards" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        T.main(["--preset", "smoke", "--planners", "greedy"])
    assert "PlannerConfig.kind" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        T.main(["--preset", "smoke", "--rounds", "0"])
    assert "--rounds must be a positive int, got 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        T.main(["--preset", "smoke", "--score", "held", "--methods", "VFS,Raw Image"])
    assert "--score held reads skill values: it applies to --methods VFS,VFS exact,VFS gated only" in \
        capsys.readouterr().err


@pytest.mark.slow
def test_mjx_backend_runs_the_episode_as_one_jitted_scan(smoke):
    """The accelerator path on the CPU (slow here: MJX compiles the whole episode)."""
    _, args, payload = smoke
    again = T.main(args + ["--methods", "Oracle State", "--planners", "random", "--backend", "mjx"])
    mine = [r for r in again["rows"] if "--backend mjx" in r["run"]["command"]]  # beside earlier calls' rows
    assert again["skills_backend"] == "mjx" and len(mine) == 1 and mine[0]["method"] == "Oracle State"
    assert 0 <= mine[0]["success"] <= 1


def test_merge_from_keeps_each_row_with_its_own_call_and_refuses_another_preset(tmp_path):
    from experiments import runinfo
    from vfs_jax.run import write_json

    def table(cmd, commit, methods, preset="cpu"):
        rows = [{"task": "Tabletop-O5", "method": m, "planner": "cem", "cost": "sum", "success": 0.5, "n": 4,
                 "ci95": [0.2, 0.8], "success_first20": 0.5} for m in methods]
        return {"preset": preset, "command": cmd, "commit": commit, "date": "2026-12-17", "wall_s": 60.0,
                "device_kind": "cpu", "backend": "cpu", "rows": rows, "tasks": {"Tabletop-O5": {
                    "horizon": 7, "budget": 14, "episodes": 4, "solver_reach": {"pairs": {"reached": 4, "tried": 4}},
                    "models": {"VFS": {"train_transitions": 64}}}},
                "paper": runinfo.paper_table("table3_manipulation_success")}

    write_json(tmp_path / "a" / "table3.json", table("python -m experiments.train_manip --a", "aaa",
                                                     ["VFS", "Raw Image"]))
    write_json(tmp_path / "b" / "table3.json", table("python -m experiments.train_manip --b", "bbb", ["VAE", "VFS"]))
    out = T.main(["--merge-from", str(tmp_path / "b"), "--results", str(tmp_path / "a")])
    by = {r["method"]: r["run"]["commit"] for r in out["rows"]}
    assert by == {"Raw Image": "aaa", "VAE": "bbb", "VFS": "bbb"}  # b's VFS row replaces a's
    md = (tmp_path / "a" / "table3.md").read_text()
    assert "- Raw Image: `python -m experiments.train_manip --a`, commit aaa" in md and "VAE, VFS: `" in md
    write_json(tmp_path / "c" / "table3.json", table("python -m experiments.train_manip --c", "ccc", ["VFS"], "full"))
    with pytest.raises(SystemExit):
        T.main(["--merge-from", str(tmp_path / "c"), "--results", str(tmp_path / "a")])
    assert json.loads((tmp_path / "a" / "table3.json").read_text())["rows"] == out["rows"]  # left as it was
