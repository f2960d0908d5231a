"""Table-top throughput: MJX physics steps/s and MoveANearB executions/s, and C MuJoCo on the CPU.

    python -m experiments.bench_manip --batches 1024,8192 --json docs/bench_manip_cpu.json
    python -m experiments.bench_manip --task Tabletop-O5 --reset-batch 4 --batches "" --c-steps 1000  # reset compile

MJX: `jit(vmap(...))` over `batch` scenes; physics = `--control-steps` control steps of 20 physics steps
holding the arm's home targets (contacts on, all objects on the table); skills = reset + one random
valid skill (14 control steps = 280 physics steps + 14 IK solves). C MuJoCo: `mj_step` in a Python loop
on one thread, same model and start state. Compile times are reported separately.
"""

import argparse
import time

import jax
import jax.numpy as jnp
import mujoco

import envs.manip as manip
from envs.manip import reference
from experiments import runinfo


def _timed(fn, *args, repeats=1):
    """(compile seconds, seconds per call) for jit(fn) compiled ahead of time, then called `repeats` times."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(repeats):
        jax.block_until_ready(compiled(*args))
    return compile_s, (time.perf_counter() - t0) / repeats


def bench_physics(env, batch: int, control_steps: int) -> dict:
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), batch))

    def run(s):
        act = jnp.concatenate([s.data.qpos[:7], jnp.zeros(1)])
        return jax.lax.fori_loop(0, control_steps, lambda _, s: env.step_control(s, act), s)

    compile_s, secs = _timed(jax.vmap(run), states, repeats=1 if jax.default_backend() == "cpu" else 3)
    steps = batch * control_steps * env.config.substeps
    return {"what": "mjx_physics", "batch": batch, "physics_steps_per_s": steps / secs, "compile_s": compile_s,
            "seconds": secs}


def bench_skills(env, batch: int) -> dict:
    keys = jax.random.split(jax.random.PRNGKey(1), batch)
    compile_s, secs = _timed(jax.vmap(lambda k: env.random_execution(k)[3].success), keys)
    return {"what": "mjx_skills", "batch": batch, "skills_per_s": batch / secs,
            "physics_steps_per_s": batch * manip.skills.CONTROL_STEPS * env.config.substeps / secs,
            "compile_s": compile_s, "seconds": secs}


def bench_reset(env, batch: int) -> list[dict]:
    """Compile time and resets/s of `jit(vmap(env.reset))` (positions from `layout.positions`), beside the same
    reset followed by `mjx.forward` (the dynamics the reset used to compute, session 16)."""
    from mujoco import mjx

    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    rows = []
    for what, fn in (("reset", env.reset), ("reset_then_mjx_forward",
                                            lambda k: mjx.forward(env.physics.mx, env.reset(k).data))):
        compile_s, secs = _timed(jax.vmap(fn), keys)
        rows.append({"what": what, "batch": batch, "compile_s": compile_s, "resets_per_s": batch / secs})
    return rows


def bench_c(env, steps: int) -> dict:
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    m, d = reference.to_mujoco(env.physics, state)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    secs = time.perf_counter() - t0
    per_skill = manip.skills.CONTROL_STEPS * env.config.substeps
    return {"what": "c_mujoco_1thread", "batch": 1, "physics_steps_per_s": steps / secs,
            "skills_per_s_physics_only": steps / secs / per_skill, "seconds": secs}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="Tabletop-O10")
    p.add_argument("--batches", default="1024,8192")
    p.add_argument("--skill-batches", default=None, help="batches for skill executions (default: --batches)")
    p.add_argument("--control-steps", type=int, default=2)
    p.add_argument("--c-steps", type=int, default=20000)
    p.add_argument("--reset-batch", type=int, default=0, help="also time the reset's compile at this batch (0: no)")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    env = manip.make(a.task)
    info, rows = dict(task=a.task, **runinfo.meta()), []

    def emit(row: dict) -> None:  # print each row and rewrite the JSON, so a run cut short keeps its rows
        rows.append({**row, **info})
        print(row, flush=True)
        runinfo.write_json(a.json, rows)

    for row in bench_reset(env, a.reset_batch) if a.reset_batch else []:
        emit(row)
    emit(bench_c(env, a.c_steps))
    for b in [int(x) for x in a.batches.split(",") if x]:
        emit(bench_physics(env, b, a.control_steps))
    for b in [int(x) for x in (a.skill_batches if a.skill_batches is not None else a.batches).split(",") if x]:
        emit(bench_skills(env, b))


if __name__ == "__main__":
    main()
