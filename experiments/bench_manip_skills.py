"""MoveANearB executions/s with the camera image, MJX beside C MuJoCo (`envs.manip.cskill`) on the same scenes.

    python -m experiments.bench_manip_skills --task Tabletop-O10 --batch 64 --json docs/bench_manip_skills_cpu.json

Each row runs one skill from each of `--batch` random scenes (a random valid skill each) and renders the
end state with the one camera (`envs.manip.render`, 64x64 RGB-D), the image the critics and the planner
read. `mjx`: `jit(vmap(step + render))`. `c`: `CSkillStep` (JAX plan, C MuJoCo physics on `--threads`
host threads) then `jit(vmap(render))`; its rows split the time into physics and camera. `render`: the
camera alone. Both backends start from the same scenes, and their outcomes are compared (agreement).
Compile times are reported apart from the timed calls.
"""

import argparse
import os
import sys
import time

import jax
import numpy as np

import envs.manip as manip
from envs.manip import core, skills
from envs.manip.cskill import CSkillStep
from experiments import runinfo


def _time(fn, *args, repeats: int = 1):
    """(first-call seconds, seconds per later call) of fn(*args)."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(repeats):
        out = jax.block_until_ready(fn(*args))
    return out, first, (time.perf_counter() - t0) / repeats


def scenes(env, batch: int, seed: int = 0):
    def one(k):
        k1, k2 = jax.random.split(k)
        s = env.reset(k1)
        return s, skills.random_valid_skill(k2, s.present)

    return jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(seed), batch))


def run(task: str, batch: int, threads: int, repeats: int, mjx_batch: int | None, log=print,
        mjx_only: bool = False) -> list[dict]:
    """The rows (render, c, mjx, agreement; `mjx_only`: the mjx row alone, for batches the C row would take
    minutes over)."""
    env = manip.make(task)
    start, skill = scenes(env, batch)
    rows = []
    if mjx_only:
        rows.append(_mjx_row(env, start, skill, min(mjx_batch or batch, batch))[0])
        log(rows[-1])
        return rows
    render = jax.jit(jax.vmap(env.render))
    _, r_first, r_s = _time(render, start, repeats=repeats)
    rows.append({"what": "render", "batch": batch, "images_per_s": batch / r_s, "ms_per_image": 1e3 * r_s / batch,
                 "compile_s": r_first - r_s})
    log(rows[-1])
    c = CSkillStep(env, threads)
    (c_end, c_info), c_first, c_s = _time(c, start, skill, repeats=repeats)
    _, _, cr_s = _time(render, c_end, repeats=repeats)
    rows.append({"what": "c", "threads": threads, "batch": batch, "skills_per_s": batch / (c_s + cr_s),
                 "skills_per_s_physics_only": batch / c_s, "physics_s": c_s, "render_s": cr_s,
                 "compile_s": c_first - c_s, "success": float(np.mean(c_info.success))})
    log(rows[-1])
    nb = min(mjx_batch or batch, batch)
    row, m_end, m_info = _mjx_row(env, start, skill, nb)
    rows.append(row)
    log(rows[-1])
    pos = lambda s: np.asarray(jax.vmap(lambda x: core.object_pos(env.physics, x.data))(s))[:, :10]
    c_sub = jax.tree.map(lambda x: x[:nb], (c_end, c_info))
    same = np.asarray(c_sub[1].success) == np.asarray(m_info.success)
    err = np.abs(pos(c_sub[0]) - pos(m_end)).max(axis=(1, 2))
    rows.append({"what": "agreement", "scenes": nb, "same_success": float(same.mean()),
                 "max_object_pos_diff_m": float(err.max()), "median_object_pos_diff_m": float(np.median(err))})
    log(rows[-1])
    return rows


def _mjx_row(env, start, skill, nb: int):
    """(row, end states, skill info) of `jit(vmap(step + render))` over the first `nb` scenes, timed once after
    its compile."""
    sub = jax.tree.map(lambda x: x[:nb], (start, skill))
    step = jax.jit(jax.vmap(lambda s, k: (lambda out: (out, env.render(out[0])))(env.step(s, k))))
    ((m_end, m_info), _), m_first, m_s = _time(step, *sub, repeats=1)
    row = {"what": "mjx", "batch": nb, "skills_per_s": nb / m_s, "seconds": m_s, "compile_s": m_first - m_s,
           "success": float(np.mean(m_info.success))}
    return row, m_end, m_info


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="Tabletop-O10", choices=manip.NAMES)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--mjx-batch", type=int, default=None, help="scenes for the MJX row (default: --batch)")
    p.add_argument("--threads", type=int, default=None, help="C MuJoCo threads (default: the cores)")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--mjx-only", action="store_true", help="the MJX row alone (no render, C or agreement rows)")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    for name in ("batch", "repeats"):
        if getattr(a, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    threads = a.threads or os.cpu_count() or 1
    command = " ".join(["python -m experiments.bench_manip_skills", *sys.argv[1:]])
    done = []

    def emit(row):  # print each row and rewrite the JSON, so a run cut short keeps its rows
        print(row)
        done.append(row)
        runinfo.write_json(a.json, {"task": a.task, "rows": done, "command": command, **runinfo.meta()})

    run(a.task, a.batch, threads, a.repeats, a.mjx_batch, log=emit, mjx_only=a.mjx_only)


if __name__ == "__main__":
    main()
