"""`train_maze --jobs N` (experiments/maze_jobs.py): the children's command lines, the order, the table lock,
failures reported by task, and (slow) a 2-job call equal to the same call run task after task."""

import json
import threading
import time

import pytest

from experiments import maze_jobs as J


def test_a_child_gets_the_callers_arguments_with_its_own_task_and_one_job():
    argv = ["--preset", "smoke", "--tasks", "A,B", "--jobs", "2", "--out", "x", "--tasks=C", "--jobs=3", "--seeds", "2"]
    assert J.child_argv(argv, "B") == ["--preset", "smoke", "--out", "x", "--seeds", "2", "--tasks", "B", "--jobs", "1"]


def test_longest_tasks_start_first_and_ties_keep_their_order():
    chunks = {"a": 20, "b": 60, "c": 40, "d": 60}
    assert J.longest_first(["a", "b", "c", "d"], chunks.get) == ["b", "d", "c", "a"]


def test_each_child_is_capped_at_a_share_of_an_accelerator_but_not_on_the_cpu(monkeypatch):
    monkeypatch.delenv("XLA_PYTHON_CLIENT_MEM_FRACTION", raising=False)
    assert J.child_env(4, "gpu")["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.225"
    assert "XLA_PYTHON_CLIENT_MEM_FRACTION" not in J.child_env(4, "cpu")
    monkeypatch.setenv("XLA_PYTHON_CLIENT_MEM_FRACTION", "0.5")  # the caller's own setting wins
    assert J.child_env(4, "gpu")["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.5"


def test_the_parent_and_its_accelerator_children_allocate_on_demand_unless_the_caller_chose(monkeypatch):
    for k in ("XLA_PYTHON_CLIENT_PREALLOCATE", J.PARENT_FLAG):  # recorded, so teardown undoes what lean_parent sets
        monkeypatch.setenv(k, "")
        monkeypatch.delenv(k)
    J.lean_parent()
    import os

    assert os.environ["XLA_PYTHON_CLIENT_PREALLOCATE"] == "false"
    env = J.child_env(2, "gpu")
    assert env["XLA_PYTHON_CLIENT_PREALLOCATE"] == "false" and J.PARENT_FLAG not in env
    assert "XLA_PYTHON_CLIENT_PREALLOCATE" not in J.child_env(2, "cpu")  # the parent's flag stays with the parent
    monkeypatch.setenv("XLA_PYTHON_CLIENT_PREALLOCATE", "true")  # the caller's choice reaches the children
    monkeypatch.delenv(J.PARENT_FLAG)
    J.lean_parent()
    assert J.child_env(2, "gpu")["XLA_PYTHON_CLIENT_PREALLOCATE"] == "true"


def test_the_table_lock_makes_read_merge_write_exclusive(tmp_path):
    """Two writers each add their key to one JSON file, sleeping between read and write: without the lock one
    key would be lost."""
    f = tmp_path / "t.json"
    f.write_text("{}")

    def add(key):
        with J.table_lock(tmp_path):
            rows = json.loads(f.read_text())
            time.sleep(0.2)
            f.write_text(json.dumps({**rows, key: 1}))

    threads = [threading.Thread(target=add, args=(k,)) for k in "ab"]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert json.loads(f.read_text()) == {"a": 1, "b": 1}


def test_jobs_run_at_most_n_at_once_and_a_failure_names_its_task(tmp_path, monkeypatch):
    (tmp_path / "fake_task.py").write_text(
        "import sys, time\ntask = sys.argv[sys.argv.index('--tasks') + 1]\ntime.sleep(0.5)\n"
        "print(f'{task}: success 1.00 (eps 0.05)')\nsys.exit(3 if task == 'bad' else 0)\n")
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    out = J.run_jobs(["--preset", "smoke"], ["ok1", "bad", "ok2"], 2, tmp_path / "logs", "cpu", module="fake_task",
                     poll_s=0.05)
    rows = out["tasks"]
    assert {t: r["rc"] for t, r in rows.items()} == {"ok1": 0, "bad": 3, "ok2": 0}
    assert rows["ok2"]["started_s"] >= 0.4  # the third waited for a free job
    assert "ok1: success 1.00" in (tmp_path / "logs" / "ok1.log").read_text()
    with pytest.raises(ValueError, match="jobs must be >= 1"):
        J.run_jobs([], ["a"], 0, tmp_path / "logs", "cpu")


def test_a_bad_jobs_count_is_refused_before_any_work(capsys):
    from experiments import train_maze

    with pytest.raises(SystemExit, match="--jobs must be >= 1"):
        train_maze.main(["--preset", "smoke", "--jobs", "0"])


@pytest.mark.slow  # two smoke tasks twice: ~2.5 min on 2 cores
def test_two_jobs_give_the_rows_of_the_same_call_run_task_after_task(tmp_path):
    from experiments import train_maze

    args = ["--preset", "smoke", "--critics", "oracle", "--policies", "oracle", "--tasks",
            "KeyCorridorGoal-S3R3,MultiRoom-N2-S4"]
    train_maze.main([*args, "--jobs", "2", "--out", str(tmp_path / "par")])
    train_maze.main([*args, "--out", str(tmp_path / "seq")])
    par, seq = (J.tables(tmp_path / k / "results") for k in ("par", "seq"))
    strip = lambda rows: {t: {k: v for k, v in r.items() if k not in ("run", "train_s")} for t, r in rows.items()}
    assert set(par[0]) == set(seq[0]) == {"KeyCorridorGoal-S3R3", "MultiRoom-N2-S4"}
    assert strip(par[0]) == strip(seq[0]) and strip(par[1]) == strip(seq[1])
    jobs = json.loads((tmp_path / "par" / "results" / "jobs.json").read_text())
    assert jobs["jobs"] == 2 and all(r["rc"] == 0 for r in jobs["tasks"].values())
