"""Where `train_skills`' GoTo phase spends its time before the first chunk: the start-pool fill (as
`starts.filled` runs it, its walker step compiled apart), init, the chunk's trace and compile, then three timed
chunks (docs/BENCHMARKS.md, session 25: the fill and the compile are ~90% of the full preset's GoTo phase on one
H100).

    python -m experiments.probe_skills_phases [--preset smoke|cpu|full]
"""

import argparse
import time

import jax

from experiments import train_skills as T
from vfs_jax.rl.actor_critic import A2C
from vfs_jax.skills import default_library
from vfs_jax.skills.learned import SkillNet, goto_ids
from vfs_jax.skills.starts import StartSampler, compiled


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", choices=tuple(T.PRESETS), default="full")
    name = ap.parse_args(argv).preset
    p = T.PRESETS[name]
    sampler = StartSampler(p.tasks, p.walkers, p.pool, size=p.size)
    a2c = A2C(p.a2c, SkillNet(goto_ids(default_library()), shared=p.shared), sampler, None)
    init_fn, chunk_fn, step = T._jitted(a2c)
    key = jax.random.PRNGKey(0)
    t = time.perf_counter()

    def lap(what, out):
        nonlocal t
        jax.block_until_ready(out)
        print(f"{name} {what}: {time.perf_counter() - t:.1f} s", flush=True)
        t = time.perf_counter()
        return out

    walker_init, _ = compiled(sampler)  # what `starts.filled` runs, split into its compile and its steps
    pool = lap("walker init (incl. compile)", walker_init(key))
    walk = lap("walker step compile", step.lower(pool).compile())
    for _ in range(sampler.fill_steps):
        pool = walk(pool)
    pool = lap(f"fill: {sampler.fill_steps} walker steps", pool)
    state = lap("init (incl. compile)", init_fn(key, pool))
    lowered = lap("chunk lower", chunk_fn.lower(state))
    chunk = lap("chunk compile", lowered.compile())
    for i in range(3):
        state, m = lap(f"chunk {i} run ({p.a2c.updates_per_chunk} updates x {p.a2c.n_envs} envs)", chunk(state))


if __name__ == "__main__":
    main()
