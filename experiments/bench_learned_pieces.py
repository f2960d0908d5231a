"""Where the learned SMDP step's time goes: each piece timed alone at one batch of states.

    python -m experiments.bench_learned_pieces --skills runs/skills/cpu --task MultiRoom-N4-S5 --batch 160

The pieces: the critics' Z(s) (and inside it the tabled per-pose hidden layer, the same with the output
columns and their sigmoid), a GoTo skill's map (`LearnedPolicy.begin`), its soft value iteration alone (random
maps of the same shape), the critics' reachability alone, and whole executions of a learned GoTo and of a given
skill under a traced skill id (as the DDQN runs them). Batch 160 is the cpu preset's DDQN (5 runs x 32 envs).
"""

import argparse
import time

import jax
import jax.numpy as jnp

import envs.maze as M
from experiments import runinfo
from vfs_jax import nets
from vfs_jax.skills import default_library, execute
from vfs_jax.skills.bundle import load_skills
from vfs_jax.vfs import skill_obs


def _time(f, *args, repeats: int = 5) -> tuple[float, float]:
    """(best seconds of `repeats` calls, compile seconds) of jit(f)(*args)."""
    f = jax.jit(f)
    t0 = time.perf_counter()
    jax.block_until_ready(f(*args))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        best = min(best, time.perf_counter() - t0)
    return best, compile_s


def pieces(skills_dir: str, task: str, batch: int) -> list[dict]:
    env, lib = M.make(task), default_library()
    sk = load_skills(skills_dir)
    crit, cp, pol = sk.critics, sk.critic_params, sk.policy
    goto = next(i for i, s in enumerate(lib) if s.kind == "goto")
    given = next(i for i, s in enumerate(lib) if s.kind != "goto")
    states = env.reset_batch(jax.random.PRNGKey(1), batch)
    obs = skill_obs(states)
    hidden = jax.vmap(lambda o: nets.pose_hidden(crit.module, cp, nets.blank_agent(o.image), o.carrying))
    cols = list(range(2 * crit.dim + 1))
    w, h = obs.image.shape[-3:-1]
    k = jax.random.split(jax.random.PRNGKey(0), 2)
    a, p = jax.random.uniform(k[0], (batch, w, h, 4)) ** 8, jax.random.uniform(k[1], (batch, w, h, 4))
    pose = tuple(jnp.full(batch, v, jnp.int32) for v in (1, 1, 0))
    rounds = tuple(sorted({int(r) for r in crit.rounds}))
    traced = lambda sid: (lambda s: jax.vmap(lambda x: execute(env, x, jnp.int32(sid) + 0 * x.step_count, pol,
                                                               lib).steps)(s))
    rows = [
        ("critics Z(s)", lambda o: crit(cp, o), obs),
        ("  per-pose hidden layer (tabled)", hidden, obs),
        ("  + every output column", lambda o: nets.pose_out(cp, hidden(o), cols), obs),
        ("  + their sigmoid", lambda o: jax.nn.sigmoid(nets.pose_out(cp, hidden(o), cols)), obs),
        ("  reachability alone (random passable map)",
         lambda p: jax.vmap(lambda q, x, y, d: nets.reach(q, (x, y, d), crit.gamma, rounds)[-1])(p, *pose), p),
        ("GoTo map (LearnedPolicy.begin)", lambda s: jax.vmap(lambda x: pol.begin(x, jnp.int32(goto)))(s), states),
        ("  its soft value iteration alone (random maps)",
         lambda a, p: nets.value_iteration(a, jnp.zeros_like(a), p, pol.net.gamma, pol.net.tau)[0], a, p),
        (f"execution of {lib[goto].kind}({lib[goto].obj}), traced id", traced(goto), states),
        (f"execution of {lib[given].kind}({lib[given].obj}), traced id", traced(given), states),
    ]
    out = []
    for name, f, *args in rows:
        t, c = _time(f, *args)
        out.append({"piece": name, "ms": 1e3 * t, "us_per_state": 1e6 * t / batch, "compile_s": c})
        print(f"| {name} | {1e3 * t:,.1f} | {1e6 * t / batch:,.0f} | {c:.1f} |", flush=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--skills", default="runs/skills/cpu", help="train_skills --out folder")
    ap.add_argument("--task", choices=M.NAMES, default="MultiRoom-N4-S5")
    ap.add_argument("--batch", type=int, default=160)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    if a.batch < 1:
        raise SystemExit(f"--batch must be >= 1, got {a.batch}")
    info = runinfo.meta()
    print(f"{a.task}, batch {a.batch}, skills {a.skills}; {info['backend']} {info['device_kind']}, "
          f"jax {info['jax']}, commit {info['commit']}\n| piece | ms | us/state | compile s |\n|---|---|---|---|")
    rows = pieces(a.skills, a.task, a.batch)
    runinfo.write_json(a.json, {**info, "task": a.task, "batch": a.batch, "skills": a.skills, "rows": rows})
    return rows


if __name__ == "__main__":
    main()
