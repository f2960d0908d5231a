"""Success of the 90 MoveANearB skills over random valid executions, overall, per skill and by failure cause.

    python -m experiments.manip_skills --episodes 1000 --json docs/manip_skills_cpu.json

Each execution is a fresh random scene (`--task`) and a uniformly random skill whose A and B are on the
table; executions run `--batch` at a time in one jitted, vmapped call (reset + skill). A skill succeeds
when A ends released with a footprint gap to B below 5 cm (`envs.manip.goals.NEAR`).

It also checks the skill values V = gamma ** T * 1{success} (`envs.manip.skills.value`) against their
closed form (1 held / gamma ** 14 to move / 0 absent, `closed_form_values`) and counts, per case, where
they disagree (a failed move). `--repeat` runs each skill a second time from where it ended, so the
"held" case (an immediate success) is checked on executions too; it doubles the cost. `--backend c` runs
the same scenes and skills with the physics on C MuJoCo (`envs.manip.cskill`), about 15x faster on a CPU.
"""

import argparse
import time

import jax
import numpy as np

import envs.manip as manip
from envs.manip.cskill import CSkillStep
from envs.manip.skills import FAILURES
from experiments import runinfo

CASES = ("absent", "to_move", "held")


def _case(closed, gamma):
    """The closed form's case index into CASES: 0 absent, 1 to move (gamma ** 14), 2 held (1)."""
    return np.where(closed >= 1.0, 2, np.where(closed > 0, 1, 0))


def value_check(closed, info, gamma: float) -> dict:
    """Per closed-form case: executions, and those whose executed value differs from the closed form."""
    v = np.where(info.success, np.float32(gamma) ** info.steps.astype(np.float32), 0.0)
    case, wrong = _case(closed, gamma), np.abs(v - closed) > 1e-6
    return {c: {"n": int((case == i).sum()), "wrong": int((wrong & (case == i)).sum())} for i, c in enumerate(CASES)}


def _c_runner(env, repeat: bool):
    """The same executions as `Env.random_execution` (same keys, same scenes and skills), physics on C MuJoCo."""
    ph, cstep = env.physics, CSkillStep(env)
    closed = lambda s, k: manip.skills.closed_form_values(ph, s)[k]

    def prep(key):
        k_reset, k_skill = jax.random.split(key)
        s = env.reset(k_reset)
        k = manip.skills.random_valid_skill(k_skill, s.present)
        return s, k, closed(s, k)

    prep, closed_b = jax.jit(jax.vmap(prep)), jax.jit(jax.vmap(closed))

    def fn(keys):
        start, skill, c0 = prep(keys)
        end, info = cstep(start, skill)
        out = (skill, info, c0)
        return (*out, cstep(end, skill)[1], closed_b(end, skill)) if repeat else out

    return fn


def run(task: str, episodes: int, batch: int, seed: int = 0, log=print, repeat: bool = False,
        backend: str = "mjx") -> dict:
    env = manip.make(task)
    ph = env.physics

    def one(key):
        start, skill, end, info = env.random_execution(key)
        out = (skill, info, manip.skills.closed_form_values(ph, start)[skill])
        if repeat:  # the same skill again: its relation now holds wherever the first execution succeeded
            out = (*out, env.step(end, skill)[1], manip.skills.closed_form_values(ph, end)[skill])
        return out

    fn = jax.jit(jax.vmap(one)) if backend == "mjx" else _c_runner(env, repeat)
    keys = jax.random.split(jax.random.PRNGKey(seed), -(-episodes // batch) * batch).reshape(-1, batch, 2)
    t0 = time.perf_counter()
    jax.block_until_ready(fn(keys[0]))
    compile_s = time.perf_counter() - t0
    outs, t1 = [], time.perf_counter()
    for i, k in enumerate(keys):
        outs.append(jax.device_get(fn(k)))
        done = min((i + 1) * batch, episodes)
        rate = np.concatenate([o[1].success for o in outs])[:done].mean()
        log(f"[{task}] {done}/{episodes} executions, success so far {rate:.3f}, {time.perf_counter() - t1:.0f}s")
    run_s = time.perf_counter() - t1
    skill = np.concatenate([o[0] for o in outs])[:episodes]
    info = jax.tree.map(lambda *x: np.concatenate(x)[:episodes], *[o[1] for o in outs])
    per_skill = {}
    for s in range(manip.N_SKILLS):
        m = skill == s
        if m.any():
            per_skill[manip.skill_name(s)] = {"n": int(m.sum()), "success": float(info.success[m].mean())}
    causes = {FAILURES[c]: int((info.failure == c).sum()) for c in range(1, len(FAILURES))}
    cat = lambda j: np.concatenate([o[j] for o in outs])[:episodes]
    gamma = manip.skills.GAMMA
    values = {"gamma": gamma, "first": value_check(cat(2), info, gamma)}
    if repeat:
        info2 = jax.tree.map(lambda *x: np.concatenate(x)[:episodes], *[o[3] for o in outs])
        values["repeat"] = value_check(cat(4), info2, gamma)
    return {
        "task": task, "episodes": episodes, "success": float(info.success.mean()),
        "failures": causes, "mean_gap_m": float(info.gap[info.success].mean()) if info.success.any() else None,
        "disturbed_over_2cm": float((info.disturbed > 0.02).mean()),
        "control_steps_per_skill": manip.skills.CONTROL_STEPS, "physics_steps_per_skill":
            manip.skills.CONTROL_STEPS * env.config.substeps, "seconds_per_skill_sim": manip.skills.CONTROL_STEPS
            * env.physics.dt, "compile_s": compile_s, "run_s": run_s, "executions_per_s": episodes / run_s,
        "batch": batch, "backend": backend, "values": values, **runinfo.meta(), "per_skill": per_skill,
    }


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--batch", type=int, default=250)
    p.add_argument("--tasks", default="Tabletop-O5,Tabletop-O10")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None)
    p.add_argument("--repeat", action="store_true", help="run each skill twice (checks the held case's value)")
    p.add_argument("--backend", choices=("mjx", "c"), default="mjx", help="MJX, or C MuJoCo (envs.manip.cskill)")
    a = p.parse_args()
    if a.episodes < 1 or a.batch < 1:
        p.error("--episodes and --batch must be >= 1")
    results = []
    for task in a.tasks.split(","):
        r = run(task, a.episodes, min(a.batch, a.episodes), a.seed, repeat=a.repeat, backend=a.backend)
        worst = sorted(r["per_skill"].items(), key=lambda kv: kv[1]["success"])[:5]
        print(f"{task}: success {r['success']:.3f} over {a.episodes} executions; failures {r['failures']}; "
              f"{r['executions_per_s']:.1f} executions/s (compile {r['compile_s']:.0f}s)")
        print("  values vs closed form (n, wrong):", {k: {c: (v["n"], v["wrong"]) for c, v in d.items()}
                                                       for k, d in r["values"].items() if k != "gamma"})
        print("  lowest per-skill success:", ", ".join(f"{k} {v['success']:.2f} (n={v['n']})" for k, v in worst))
        results.append(r)
        runinfo.write_json(a.json, results)  # after every task: a run cut short keeps the finished ones


if __name__ == "__main__":
    main()
