"""`train_maze --jobs N`: a call's tasks as N concurrent processes on the same device(s), one task each.

A task's DDQN chunk is a long chain of small kernels (skill loops of up to tau steps inside `lax.scan`), so one
process leaves a GPU idle between them and while it compiles; other tasks' processes fill those gaps. Each child
is the same command with `--tasks <task> --jobs 1`: its checkpoints are its own (`<out>/<task>`), and it merges
its rows into the shared tables under `table_lock`. On a GPU each child allocates on demand, capped at an equal
share of the device memory (`XLA_PYTHON_CLIENT_MEM_FRACTION`, unless set): eight children preallocating 0.9 / 8
each ran out of memory creating their cuBLAS handles (session 34, one H200). Measured there on the full preset,
eight jobs ran each chunk 7-10x slower than one task alone: no faster in all (results/gpu_s34/README.md). On the
2-core CPU, jobs only share the cores.
"""

import contextlib
import fcntl
import json
import os
import pathlib
import subprocess
import sys
import time

from tqdm import tqdm

from vfs_jax.run import write_json

_VALUED = ("--tasks", "--jobs")  # options the children get their own values of


def child_argv(argv, task: str) -> list[str]:
    """`argv` without its `--tasks` and `--jobs` options (either spelling), plus `--tasks task --jobs 1`."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
            continue
        if a in _VALUED:
            skip = True
            continue
        if any(a.startswith(o + "=") for o in _VALUED):
            continue
        out.append(a)
    return [*out, "--tasks", task, "--jobs", "1"]


def longest_first(tasks, chunks_of) -> list[str]:
    """The tasks by their chunk count, longest first (stable), so the last to start is not the last to end."""
    return sorted(tasks, key=lambda t: -chunks_of(t))


PARENT_FLAG = "VFS_JOBS_PARENT"  # set where `lean_parent` turned the parent's preallocation off


def lean_parent() -> None:
    """Call before jax's backend starts: the parent of the jobs only prepares and waits, so it allocates device
    memory on demand instead of preallocating most of it away from its children (unless the caller chose)."""
    if "XLA_PYTHON_CLIENT_PREALLOCATE" not in os.environ:
        os.environ["XLA_PYTHON_CLIENT_PREALLOCATE"] = "false"
        os.environ[PARENT_FLAG] = "1"


def child_env(jobs: int, backend: str) -> dict:
    """The environment of a child: on an accelerator each of the `jobs` processes allocates on demand, up to an
    equal share of the memory (the caller's own settings win); the runtime's memory outside that pool (contexts,
    cuBLAS handles, autotuning buffers) then still finds room."""
    env = dict(os.environ)
    if env.pop(PARENT_FLAG, None):  # the parent's own setting, not the caller's
        env.pop("XLA_PYTHON_CLIENT_PREALLOCATE", None)
    if backend != "cpu":
        env.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
        env.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{0.9 / jobs:.3f}")
    return env


@contextlib.contextmanager
def table_lock(results: pathlib.Path):
    """An exclusive lock on `<results>/.lock` for a read-merge-write of the tables (concurrent children)."""
    results.mkdir(parents=True, exist_ok=True)
    with open(results / ".lock", "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _last_line(log: pathlib.Path, task: str) -> str:
    lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.startswith(f"{task}: success")]
    return lines[-1] if lines else ""


def run_jobs(argv, tasks, jobs: int, logs: pathlib.Path, backend: str, module: str = "experiments.train_maze",
             poll_s: float = 1.0) -> dict:
    """Run every task of `tasks` (in that order) as a child `python -m module` with at most `jobs` at once, each
    logging to `<logs>/<task>.log`; a progress bar counts finished tasks. Returns {"tasks": {task: {rc, wall_s,
    log, started_s}}, "wall_s"}. Ctrl-C stops the children (each resumes from its last checkpoint)."""
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    logs.mkdir(parents=True, exist_ok=True)
    env = child_env(min(jobs, len(tasks)), backend)
    todo, running, done = list(tasks), {}, {}
    t0 = time.perf_counter()
    bar = tqdm(total=len(tasks), desc=f"tasks ({jobs} jobs)", file=sys.stderr)
    try:
        while todo or running:
            while todo and len(running) < jobs:
                task = todo.pop(0)
                log = logs / f"{task}.log"
                f = open(log, "w")
                p = subprocess.Popen([sys.executable, "-m", module, *child_argv(argv, task)], stdout=f,
                                     stderr=subprocess.STDOUT, env=env)
                running[task] = (p, f, time.perf_counter(), log)
            for task, (p, f, start, log) in list(running.items()):
                if p.poll() is None:
                    continue
                f.close()
                del running[task]
                done[task] = {"rc": p.returncode, "wall_s": time.perf_counter() - start, "log": str(log),
                              "started_s": start - t0}
                bar.update(1)
                said = (_last_line(log, task) or f"{task}: done") if p.returncode == 0 else (
                    f"{task}: FAILED (exit {p.returncode}), see {log}")
                tqdm.write(said, file=sys.stderr)
            time.sleep(poll_s)
    except KeyboardInterrupt:
        for p, *_ in running.values():
            p.terminate()
        for p, f, *_ in running.values():
            p.wait()
            f.close()
        raise
    finally:
        bar.close()
    return {"jobs": jobs, "tasks": done, "wall_s": time.perf_counter() - t0}


def record(results: pathlib.Path, summary: dict, meta: dict) -> pathlib.Path:
    """`<results>/jobs.json`: the call's jobs, each task's wall and exit status, the whole wall."""
    path = results / "jobs.json"
    write_json(path, {**{k: meta.get(k) for k in ("command", "commit", "date", "backend", "device_kind", "preset")},
                      **summary})
    return path


def tables(results: pathlib.Path) -> tuple[dict, dict]:
    """(Table 1 rows, Table 2 rows) as the children left them in `results`."""
    read = lambda name: json.loads((results / name).read_text()).get("rows", {}) if (results / name).exists() else {}
    return read("table1.json"), read("table2.json")
