"""`experiments.train_skills`: the smoke preset end to end, exact resume, refusals, bad arguments."""

import dataclasses
import json
import shutil

import jax
import numpy as np
import pytest

import envs.maze as M
from experiments import train_skills as T
from vfs_jax.run import CorruptCheckpoint
from vfs_jax.vfs import skill_obs

pytestmark = pytest.mark.xdist_group("train_skills")  # one worker: the compiles are shared
SMOKE = T.PRESETS["smoke"]


@pytest.fixture(scope="module")
def smoke_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("skills_smoke")
    T.main(["--preset", "smoke", "--out", str(out)])
    return out


def test_smoke_end_to_end(smoke_out):
    tmp_path = smoke_out
    m = json.loads((tmp_path / "results" / "metrics.json").read_text())
    assert m["preset"] == "smoke" and m["reduced"] is True and m["held_out_states"] == SMOKE.held_out
    for name in ("GoTo(box)", "Pickup(box)", "Drop(box)"):
        assert m["skills"][name]["tested"] is False  # no task holds a box
    row = m["skills"]["GoTo(door)"]
    assert row["tested"] and 0 <= row["success"] <= 1 and 0 <= row["critic_accuracy"] <= 1
    per = row["per_task_critic"]["KeyCorridorGoal-S3R3"]  # one task: its breakdown is the whole
    assert per["accuracy"] == row["critic_accuracy"] and per["confusion"] == row["critic_confusion"]
    assert {"goto_s", "critics_s", "eval_s", "wall_s"} <= set(m)
    assert (tmp_path / "results" / "calibration.png").stat().st_size > 0
    assert (tmp_path / "results" / "curves.png").stat().st_size > 0


def test_learned_skills_load_and_drive_the_scripted_policy(smoke_out):
    from experiments.oracle_ceiling import run_task

    sk = T.load_skills(smoke_out)
    z = sk.critics(sk.critic_params, skill_obs(M.make("KeyCorridorGoal-S3R3").reset(jax.random.PRNGKey(0))))
    assert z.shape == (13,)
    lo, hi = sk.thresholds
    # lo == hi for a skill never runnable in the training states (`fit_thresholds`: it never reads runnable)
    assert lo.shape == hi.shape == (13,) and np.all((0 <= lo) & (lo <= hi) & (hi <= 1.0 + 1e-6))
    r = run_task("KeyCorridorGoal-S3R3", 4, policy=sk.policy, critics=sk.embed(), thresholds=sk.thresholds)
    assert r["episodes"] == 4 and 0.0 <= r["success"] <= 1.0
    with pytest.raises(FileNotFoundError, match="run `python -m experiments.train_skills"):
        T.load_skills(smoke_out / "nowhere")


def test_resume_equals_uninterrupted_and_refusals(tmp_path):
    key = jax.random.PRNGKey(5)
    _, full, _ = T.train_goto(SMOKE, tmp_path / "a", key)
    T.train_goto(SMOKE, tmp_path / "b", key, stop_after=1)  # interrupted after one chunk
    _, resumed, hist = T.train_goto(SMOKE, tmp_path / "b", key)
    assert len(hist) == SMOKE.goto_chunks
    jax.tree.map(lambda x, y: np.testing.assert_array_equal(np.asarray(x), np.asarray(y)), full.params,
                 resumed.params)
    # another config in the same folder is refused
    with pytest.raises(ValueError, match="different config"):
        T.train_goto(dataclasses.replace(SMOKE, a2c=dataclasses.replace(SMOKE.a2c, lr=3e-3)), tmp_path / "a", key)
    # a damaged checkpoint gives a clear error and stays as it was
    ck = tmp_path / "a" / "goto" / "checkpoints" / str(SMOKE.goto_chunks)
    for f in ck.rglob("*"):
        if f.is_file() and f.stat().st_size > 0:
            f.write_bytes(b"garbage")
    before = sorted(p.name for p in ck.rglob("*"))
    with pytest.raises(CorruptCheckpoint):
        T.train_goto(SMOKE, tmp_path / "a", key)
    assert sorted(p.name for p in ck.rglob("*")) == before
    shutil.rmtree(tmp_path / "b")


@pytest.mark.parametrize("argv", [["--preset", "huge"], ["--goto-net", "both"], ["--only", "critics"]])
def test_bad_arguments_fail_with_a_message(argv, capsys):
    with pytest.raises(SystemExit):
        T.main(argv)
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--preset", "smoke", "--critic-chunks", "0"], "--critic-chunks must be >= 1"),
    (["--preset", "smoke", "--critic-hidden", "0"], "--critic-hidden must be >= 1"),
    (["--preset", "smoke", "--critic-net", "per-skill", "--passable", "learned"], "needs --passable given"),
])
def test_bad_values_are_refused_before_any_work(argv, message, tmp_path):
    with pytest.raises(SystemExit, match=message):
        T.main([*argv, "--out", str(tmp_path / "x")])
    assert not (tmp_path / "x").exists()


def test_train_maze_runs_on_the_learned_skills(smoke_out, tmp_path):
    """`train_maze --critics learned --policies learned`: the DDQN over the learned critics, executing the
    learned GoTo skills; tables under results/learned with the rows labelled, never over the oracle's."""
    from experiments import train_maze as TM

    args = ["--preset", "smoke", "--critics", "learned", "--policies", "learned", "--skills", str(smoke_out),
            "--sweep", "gamma=0.9,0.95", "--out", str(tmp_path)]  # two configs: the validation choice runs too
    table1, _ = TM.main(args)
    res = tmp_path / "results" / "learned"
    t1 = json.loads((res / "table1.json").read_text())
    assert t1["critics"] == t1["policies"] == "learned" and t1["skills"] == str(smoke_out)
    smoke, task = TM.PRESETS["smoke"], TM.PRESETS["smoke"].tasks[0]
    # `train_maze --preset smoke` end to end (the default VFS; the oracle one is `make test-slow`'s)
    assert t1["preset"] == "smoke" and t1["reduced"] and t1["explore_noop"] is True
    assert t1["skills_train_s"] is None  # the skills were there: this call trained none
    assert t1["noop_targets"] is True and t1["noop_augment"] == 0.3  # the gate's default no-op targets (session 35)
    from experiments.maze_tables import NOOP_EVAL

    assert t1["rows"][task][NOOP_EVAL]["n"] == smoke.layouts * smoke.seeds  # also evaluated the way it trained
    assert t1["rows"][task]["train_s"] > 0 and "train_s_chunks" not in t1["rows"][task]  # every chunk timed
    row = t1["rows"][task]["eps_0.05"]
    assert row["n"] == smoke.layouts * smoke.seeds and 0.0 <= row["success"] <= 1.0 and 0.0 <= row["spl"] <= 1.0
    zs = json.loads((res / "table2.json").read_text())["rows"]["MultiRoom-N2-S4"]
    assert zs["skills"] == "target" and {"eps_0.05", "eps_0.0"} <= set(zs["all_skills"]) and zs["eps_0.05"]["n"] > 0
    assert zs["allowed"] == ["GoTo(door)", "GoTo(goal)", "OpenDoor"]  # the target's skills, recorded with the row
    assert "ours, all 13 skills" in (res / "table2.md").read_text()
    assert not (res / "partial").exists()  # finished tables leave no partial copy behind
    md = (res / "table1.md").read_text()
    assert "learned critics, learned policies" in md and "paper VFS" in md and "REDUCED" in md and task in md
    assert (res / f"curve_{task}.png").stat().st_size > 1000
    sw = json.loads((res / "sweep.json").read_text())["sweeps"][task]
    assert [c["gamma"] for c in sw["configs"]] == [0.9, 0.95] and len(sw["validation_spl"]) == 2
    assert sw["chosen"] == TM.choose_config(sw["validation_success"], sw["validation_spl"])
    assert t1["rows"][task]["config"] == sw["configs"][sw["chosen"]]
    cfg = json.loads((tmp_path / "learned" / TM.PRESETS["smoke"].tasks[0] / "config.json").read_text())
    assert cfg["critics"] == "learned" and len(cfg["skills"]) == 12  # the skills' fingerprint
    assert not (tmp_path / "results" / "table1.json").exists()  # the oracle tables are elsewhere


def test_a_baseline_runs_on_the_same_gated_skills_as_vfs(smoke_out, tmp_path):
    """`train_maze --repr curl` over the learned skills (the default since session 36): its gate and no-op targets
    read the learned critics apart from its input, not augmented; its own folder and label say so. (CURL: an online
    encoder with its auxiliary loss and augmentation, so the replay keeps the no-op mask beside uint8 images.)"""
    from experiments import train_maze as TM

    TM.main(["--preset", "smoke", "--repr", "curl", "--skills", str(smoke_out), "--out", str(tmp_path)])
    res = tmp_path / "results" / "curl_learned"
    t1 = json.loads((res / "table1.json").read_text())
    assert (t1["critics"], t1["policies"], t1["critic_gate"]) == ("learned", "learned", True)
    assert t1["noop_targets"] is True and t1["noop_augment"] == 0.0
    md = (res / "table1.md").read_text()
    assert "gated by the learned critics" in md and "read the skills' critics apart" in md
    task = TM.PRESETS["smoke"].tasks[0]
    assert 0.0 <= t1["rows"][task]["eps_0.05"]["success"] <= 1.0
    assert json.loads((tmp_path / "curl_learned" / task / "config.json").read_text())["ddqn"]["critic_gate"] is True


def test_critic_options_round_trip_and_old_folders_load_without_them(smoke_out, tmp_path):
    from vfs_jax.repr.critics import LearnedCritics
    from vfs_jax.skills.bundle import OPTIONS, save_skills

    sk = T.load_skills(smoke_out)
    assert sk.critics.colour_match is True  # the default since session 18
    assert sk.critics.hidden == SMOKE.critic_hidden
    off = LearnedCritics(passable="given", colour_match=False, hidden=16)  # a narrower critic (--critic-hidden)
    save_skills(tmp_path, sk.policy.params, off, off.init(jax.random.PRNGKey(0)), sk.lo, sk.hi)
    back = T.load_skills(tmp_path)
    assert back.critics.colour_match is False and back.critics.passable == "given" and back.critics.hidden == 16
    assert back.policy.net.hidden == sk.policy.net.hidden  # the GoTo network keeps its own width
    obs = skill_obs(M.make("KeyCorridorGoal-S3R3").reset(jax.random.PRNGKey(0)))
    assert back.critics(back.critic_params, obs).shape == (len(sk.lo),)
    opts = json.loads((tmp_path / OPTIONS).read_text())
    (tmp_path / OPTIONS).write_text(json.dumps({k: v for k, v in opts.items() if k != "colour_match"}))
    assert T.load_skills(tmp_path).critics.colour_match is False  # written before the option: critics without it
    (tmp_path / OPTIONS).write_text(json.dumps({k: v for k, v in opts.items() if k != "hidden"}))
    with pytest.raises(ValueError, match="does not hold this version"):  # no width kept: 32, these params are 16
        T.load_skills(tmp_path)
    (tmp_path / OPTIONS).write_text(json.dumps({**opts, "colour_match": True}))
    with pytest.raises(ValueError, match="does not hold this version"):  # its params lack the match embedding
        T.load_skills(tmp_path)


@pytest.mark.parametrize("name", sorted(T.PRESETS))
def test_every_preset_builds_its_start_pools(name):
    """Each preset's training and held-out pools are valid StartSamplers (the full preset's held-out size once
    failed only after its training, on a GPU)."""
    from vfs_jax.skills.starts import StartSampler
    p = T.PRESETS[name]
    StartSampler(p.tasks, p.walkers, p.pool, size=p.size)
    StartSampler(p.tasks, p.walkers, p.held_out * len(p.tasks), size=p.size)
    assert p.held_out >= (64 if name == "smoke" else 2000)  # the issue: >= 2,000 held-out states per task


def test_preset_with_unfillable_pool_is_refused():
    with pytest.raises(ValueError, match="held_out must give a multiple of walkers x tasks"):
        dataclasses.replace(T.PRESETS["full"], held_out=2000)
