"""Throughput of the VFS + DDQN training loop: high-level transitions/s and gradient updates/s.

    python -m experiments.bench_ddqn --preset cpu --task MultiRoom-N6 --json docs/bench_ddqn_cpu.json
    python -m experiments.bench_ddqn --critics learned --policies learned --skills runs/skills/cpu ...

Times one compiled `chunk` (vmapped over the preset's seeds x sweep configs, as `train_maze` runs it)
after a warm-up chunk, and the compile time of the chunk.
"""

import argparse
import dataclasses
import time

import jax

from experiments import runinfo
from experiments.train_maze import PRESETS, TABLE1, _compiled, _hp_grid


def bench(preset_name: str, task: str, repeats: int = 2, critics: str = "oracle", policies: str = "oracle",
          skills_dir: str = "", iters: int | None = None, **overrides) -> dict:
    """One chunk's throughput; `overrides`: DDQNConfig fields replaced (e.g. updates_per_iter, hidden)."""
    p = PRESETS[preset_name]
    cfg = p.ddqn if iters is None else dataclasses.replace(p.ddqn, iters_per_chunk=iters)
    cfg = dataclasses.replace(cfg, **overrides)
    _, init, chunk, _ = _compiled(task, cfg, critics, policies, skills_dir)
    hp, cfg_of_run = _hp_grid(p.sweep, p.seeds)
    runs = len(cfg_of_run)
    state = init(jax.random.split(jax.random.PRNGKey(0), runs), hp)
    t0 = time.perf_counter()
    compiled = chunk.lower(state, hp).compile()
    compile_s = time.perf_counter() - t0
    state, m = jax.block_until_ready(compiled(state, hp))  # warm-up: fills the replay past learning_starts
    times = []
    for _ in range(repeats):
        u0 = int(m["updates"].sum())
        t0 = time.perf_counter()
        state, m = jax.block_until_ready(compiled(state, hp))
        times.append(time.perf_counter() - t0)
    t = min(times)
    trans = runs * cfg.n_envs * cfg.iters_per_chunk
    return {"preset": preset_name, "task": task, "critics": critics, "policies": policies,
            "iters_per_chunk": cfg.iters_per_chunk, "updates_per_iter": cfg.updates_per_iter,
            "hidden": list(cfg.hidden), "runs": runs, "n_envs": p.ddqn.n_envs, "compile_s": compile_s,
            "chunk_s": t, "transitions_per_s": trans / t, "updates_per_s": (int(m["updates"].sum()) - u0) / t,
            "low_level_steps_per_s": int(m["low_steps"].sum()) / t}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", choices=tuple(PRESETS), default="cpu")
    ap.add_argument("--task", choices=TABLE1, default="MultiRoom-N6")
    ap.add_argument("--critics", choices=("learned", "oracle"), default="oracle")
    ap.add_argument("--policies", choices=("learned", "oracle"), default="oracle")
    ap.add_argument("--skills", default="runs/skills/cpu", help="train_skills folder (learned critics / policies)")
    ap.add_argument("--iters", type=int, default=None, help="high-level steps per timed chunk (default: the preset's)")
    ap.add_argument("--updates-per-iter", type=int, default=None, help="replace the preset's updates per iteration")
    ap.add_argument("--hidden", default=None, help="replace the Q-net's hidden widths, e.g. 128,128,128")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    over = {}
    if a.updates_per_iter is not None:
        over["updates_per_iter"] = a.updates_per_iter
    if a.hidden is not None:
        try:
            over["hidden"] = tuple(int(h) for h in a.hidden.split(","))
        except ValueError:
            raise SystemExit(f"--hidden must be comma-separated ints, got {a.hidden!r}") from None
        if not over["hidden"] or min(over["hidden"]) < 1:
            raise SystemExit(f"--hidden widths must be >= 1, got {a.hidden!r}")
    try:
        r = bench(a.preset, a.task, critics=a.critics, policies=a.policies,
                  skills_dir=a.skills if "learned" in (a.critics, a.policies) else "", iters=a.iters, **over)
    except ValueError as e:  # DDQNConfig's own checks name the field
        raise SystemExit(str(e)) from None
    info = runinfo.meta()
    print(f"{a.preset} {a.task} critics={a.critics} policies={a.policies} on "
          f"{info['backend']} {info['device_kind']}: {r['runs']} runs x {r['n_envs']} envs, "
          f"{r['transitions_per_s']:,.0f} SMDP transitions/s, {r['updates_per_s']:,.0f} updates/s, "
          f"{r['low_level_steps_per_s']:,.0f} low-level steps/s, compile {r['compile_s']:.1f} s")
    runinfo.write_json(a.json, {**info, "rows": [r]})
    return r


if __name__ == "__main__":
    main()
