"""Skill-level (SMDP) transitions per second with oracle skills, as in one high-level RL step.

    python -m experiments.bench_skills --json docs/bench_skills_cpu.json

Each transition computes Z(s) with the oracle critics, picks a skill with the scripted policy and
executes it to completion (up to tau = 50 low-level steps) with the oracle policy; finished episodes
restart from a fixed pool of layouts. Measured for the executor's `while_loop` and masked-`scan` modes,
and for the fast oracle (`--oracle fast`: one bit-packed forward BFS per Z(s), one reverse BFS per
execution) beside the first one (`--oracle reference`: a min-plus reverse BFS per skill), and for the
learned skills (`--oracles learned`: learned critics for Z(s), learned GoTo policies; `--skills DIR` loads a
train_skills run, otherwise fresh params of the same cost).
"""

import argparse
import statistics
import time

import jax
import jax.numpy as jnp

import envs.maze as M
from experiments import runinfo
from vfs_jax import chunks
from vfs_jax.skills import OraclePolicy, default_library, execute, oracle, reference
from vfs_jax.skills.scripted import scripted_choice

ORACLES = {"fast": (oracle.exact_values, OraclePolicy),
           "reference": (reference.exact_values, reference.ReferencePolicy),
           "learned": None}  # learned critics for Z(s) and learned GoTo policies (`_learned`)


def _learned(lib, skills_dir=None, chunk=None):
    """(values(s, lib), policy, lo, hi) of the learned skills: trained params from a train_skills folder,
    or fresh ones (the cost does not depend on the values of the params); `chunk`: the states per chunk of
    the critics' and the GoTo maps' batch (`vfs_jax.chunks`; None: the backend's default, 0: none)."""
    import dataclasses

    from vfs_jax.repr.critics import LearnedCritics
    from vfs_jax.skills.learned import LearnedPolicy, SkillNet, goto_ids
    from vfs_jax.vfs import skill_obs

    if skills_dir:
        from vfs_jax.skills.bundle import load_skills

        sk = load_skills(skills_dir)
        policy, critics, cp, (lo, hi) = sk.policy, sk.critics, sk.critic_params, sk.thresholds
    else:
        critics, net = LearnedCritics(lib), SkillNet(goto_ids(lib))
        cp, policy = critics.init(jax.random.PRNGKey(0)), LearnedPolicy(lib, net, net.init(jax.random.PRNGKey(1)))
        lo, hi = critics.thresholds
    return (lambda s, _: critics(cp, skill_obs(s), chunk)), dataclasses.replace(policy, chunk=chunk), lo, hi


def bench(name: str, batch: int, transitions: int, mode: str, repeats: int = 3, which: str = "fast",
          skills_dir=None, chunk=None) -> dict:
    env = M.make(name)
    lib = default_library()
    if which == "learned":
        exact_values, policy, lo, hi = _learned(lib, skills_dir, chunk)
    else:
        exact_values, policy_cls = ORACLES[which]
        policy, lo, hi = policy_cls(lib), 0.0, 1.0
    pool = env.reset_batch(jax.random.PRNGKey(0), 256)
    states = env.reset_batch(jax.random.PRNGKey(1), batch)

    def one(s, k):
        z = exact_values(s, lib)
        r = execute(env, s, scripted_choice(z, lib, lo, hi), policy, lib, mode)
        fresh = jax.tree.map(lambda p: p[jax.random.randint(k, (), 0, 256)], pool)
        nxt = jax.tree.map(lambda a, b: jnp.where(r.done, a, b), fresh, r.state)
        return nxt, r.steps

    def run(states, key):
        def body(c, k):
            s, steps = c
            s, n = jax.vmap(one)(s, jax.random.split(k, batch))
            return (s, steps + n.sum()), None

        return jax.lax.scan(body, (states, jnp.int32(0)), jax.random.split(key, transitions))[0]

    t0 = time.perf_counter()
    f = jax.jit(run).lower(states, jax.random.PRNGKey(2)).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(f(states, jax.random.PRNGKey(2)))
    times, low = [], 0
    for i in range(repeats):
        t0 = time.perf_counter()
        _, low = jax.block_until_ready(f(states, jax.random.PRNGKey(3 + i)))
        times.append(time.perf_counter() - t0)
    t = statistics.median(times)
    return {"env": name, "batch": batch, "mode": mode, "oracle": which, "transitions_per_s": batch * transitions / t,
            "low_level_steps_per_s": int(low) / t, "compile_s": compile_s,
            "chunk": chunks.resolve(chunk) if which == "learned" else None}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--envs", default="MultiRoom-N6,KeyCorridor-S6R3")
    p.add_argument("--batches", default="1,1024")
    p.add_argument("--modes", default="while,scan")
    p.add_argument("--oracles", default="fast", help="comma list of " + ", ".join(ORACLES))
    p.add_argument("--target", type=int, default=20000, help="transitions per timed call")
    p.add_argument("--json", default=None)
    p.add_argument("--chunks", default="auto", help="comma list of chunk sizes for --oracles learned (states "
                                                     "per chunk of the critics' and GoTo maps' batch; 0: one "
                                                     "wide vmap; auto: the backend's default)")
    p.add_argument("--skills", default=None, help="train_skills --out folder for --oracles learned (default: "
                                                   "fresh params, same cost)")
    a = p.parse_args(argv)
    rows = []
    info = runinfo.meta()
    print(f"device: {info['backend']} {info['device_kind']}, jax {info['jax']}, commit {info['commit']}")
    bad = [o for o in a.oracles.split(",") if o not in ORACLES]
    if bad:
        raise SystemExit(f"--oracles: unknown {bad}; choose from {list(ORACLES)}")
    try:
        sizes = [None if c == "auto" else chunks.resolve(int(c)) for c in a.chunks.split(",")]
    except ValueError as e:
        raise SystemExit(f"--chunks: {e}") from None
    print("| env | batch | mode | oracle | chunk | SMDP transitions/s | low-level steps/s | compile s |\n"
          "|---|---|---|---|---|---|---|---|")
    for name in a.envs.split(","):
        for b in (int(x) for x in a.batches.split(",")):
            for mode in a.modes.split(","):
                pairs = [(w, c) for w in a.oracles.split(",") for c in (sizes if w == "learned" else [None])]
                for which, chunk in pairs:
                    r = bench(name, b, max(4, min(200, a.target // b)), mode, which=which, skills_dir=a.skills,
                              chunk=chunk)
                    rows.append(r)
                    print(f"| {name} | {b} | {mode} | {which} | {r['chunk'] if r['chunk'] is not None else '-'} "
                          f"| {r['transitions_per_s']:,.0f} | {r['low_level_steps_per_s']:,.0f} "
                          f"| {r['compile_s']:.1f} |",
                          flush=True)
                runinfo.write_json(a.json, {**info, "rows": rows})  # after every row: a run cut short keeps them
    return rows


if __name__ == "__main__":
    main()
