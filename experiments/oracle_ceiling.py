"""Sufficiency and ceiling of the maze skill library: a scripted policy over the oracle VFS.

    python -m experiments.oracle_ceiling --episodes 1000 --json docs/oracle_ceiling.json

For each of the paper's six tasks, `episodes` layouts are solved in one compiled, vmapped loop of
oracle skill executions (the episode budget is MiniGrid's max_steps in low-level steps). Reports the
success rate, mean low-level steps and mean BFS-optimal low-level steps (`envs.maze.bfs.optimal_steps`,
the SPL reference) and SPL = mean(success * optimal / max(steps, optimal)).
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import envs.maze as M
from envs.maze.bfs import optimal_steps
from experiments import runinfo
from vfs_jax.skills import OraclePolicy, default_library, exact_values, execute
from vfs_jax.skills.scripted import scripted_choice
from vfs_jax.vfs import skill_obs


def run_task(name: str, episodes: int, seed: int = 0, library=None, policy=None, critics=None,
             thresholds=None) -> dict:
    """`policy` (default the oracle's) executes the skills; `critics` = (embed, params) replaces the exact
    values the script reads, with `thresholds` (lo, hi) as its three-way thresholds (default: the
    critics' exact-class midpoints)."""
    env = M.make(name)
    library = library or default_library()
    policy = policy or OraclePolicy(library)
    lo, hi = thresholds or (critics[0].thresholds if critics else (0.0, 1.0))
    values = (lambda s: critics[0](critics[1], skill_obs(s))) if critics else (lambda s: exact_values(s, library))

    def episode(key):
        s0 = env.reset(key)
        opt = optimal_steps(s0, env.plan)

        def more(c):
            s, done, *_ = c
            return ~done

        def body(c):
            s, _, steps, options, success = c
            z = values(s)
            k = scripted_choice(z, library, lo, hi)
            r = execute(env, s, k, policy, library)
            return r.state, r.done, steps + r.steps, options + 1, r.terminated & (r.reward > 0)

        init = (s0, jnp.bool_(False), jnp.int32(0), jnp.int32(0), jnp.bool_(False))
        _, _, steps, options, success = jax.lax.while_loop(more, body, init)
        return success, steps, options, opt

    t0 = time.perf_counter()
    out = jax.device_get(jax.jit(jax.vmap(episode))(jax.random.split(jax.random.PRNGKey(seed), episodes)))
    secs = time.perf_counter() - t0
    success, steps, options, opt = (np.asarray(x) for x in out)
    spl = success * opt / np.maximum(steps, opt)
    return {
        "task": name, "episodes": episodes, "success": float(success.mean()),
        "mean_steps": float(steps.mean()),
        "mean_steps_success": float(steps[success].mean()) if success.any() else None,
        "mean_optimal_steps": float(opt.mean()), "spl": float(spl.mean()), "mean_skills": float(options.mean()),
        "max_steps": env.max_steps, "seconds": secs,
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--tasks", default=",".join(M.PAPER_TASKS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None)
    p.add_argument("--critics", choices=("oracle", "learned"), default="oracle")
    p.add_argument("--policies", choices=("oracle", "learned"), default="oracle")
    p.add_argument("--skills", default="runs/skills/cpu", help="train_skills --out folder (learned critics/policies)")
    a = p.parse_args(argv)
    if a.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    policy = critics = thresholds = None
    if "learned" in (a.critics, a.policies):
        from vfs_jax.skills.bundle import load_skills

        sk = load_skills(a.skills)
        policy = sk.policy if a.policies == "learned" else None
        if a.critics == "learned":
            critics, thresholds = sk.embed(), sk.thresholds
    rows = []
    print("| task | success | mean steps | mean BFS-optimal steps | SPL | skills/episode | max_steps |")
    print("|---|---|---|---|---|---|---|")
    for name in a.tasks.split(","):
        r = run_task(name, a.episodes, a.seed, policy=policy, critics=critics, thresholds=thresholds)
        rows.append(r)
        print(f"| {name} | {r['success']:.3f} | {r['mean_steps']:.1f} | {r['mean_optimal_steps']:.1f} | {r['spl']:.3f} "
              f"| {r['mean_skills']:.1f} | {r['max_steps']} |", flush=True)
    runinfo.write_json(a.json, {**runinfo.meta(), "critics": a.critics, "policies": a.policies,
                                "skills": a.skills if "learned" in (a.critics, a.policies) else None, "rows": rows})
    return rows


if __name__ == "__main__":
    main()
