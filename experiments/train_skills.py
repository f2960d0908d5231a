"""Learned maze skills and critics: train the GoTo skills (A2C), then the critics of all 13 skills
(policy evaluation), then measure both against the oracle on held-out start states.

    python -m experiments.train_skills [--preset smoke|cpu|full] [--out DIR] [--results DIR]

Writes `<out>/goto/` and `<out>/critics/` (orbax checkpoints, config, history; re-running resumes),
and `<results>/metrics.json`, `curves.png`, `calibration.png`. `smoke` writes under --out only.
"""

import argparse
import dataclasses
import functools
import pathlib
import sys
import time

import jax
import numpy as np

from experiments import runinfo
from vfs_jax import shard
from vfs_jax.repr.critics import LearnedCritics
from vfs_jax.rl.actor_critic import A2C, A2CConfig
from vfs_jax.rl.policy_eval import NEGATIVE_NORMS, CriticConfig, CriticTrainer
from vfs_jax.run import Ahead, Run, run_chunks, write_json
from vfs_jax.skills import default_library
from vfs_jax.skills.bundle import BEFORE_OPTIONS, load_skills, save_skills  # noqa: F401 - load_skills is this entry point's API
from vfs_jax.skills.learned import LearnedPolicy, SkillNet, goto_ids
from vfs_jax.skills.starts import TASKS, StartSampler, compiled, filled

ROOT = pathlib.Path(__file__).resolve().parents[1]
# CriticConfig fields added after runs were written, with their defaults: a run folder's config holds one
# only where it differs, so the folders written before keep resuming
CRITIC_ADDED = {"negative_norm": "pooled"}


@dataclasses.dataclass(frozen=True)
class Preset:
    name: str
    tasks: tuple[str, ...]
    walkers: int
    pool: int
    a2c: A2CConfig
    goto_chunks: int
    critic: CriticConfig
    critic_chunks: int
    held_out: int  # held-out states per task
    shared: bool = True
    results: str = "results/skills"
    size: int = 25  # grids pad to size x size (the largest task's side)
    critic_hidden: int = 32  # the critics' per-pose width (LearnedCritics.hidden); the GoTo network keeps 32

    def __post_init__(self):
        # the start pools are filled walker by walker, task by task: catch a size that cannot fill before any work
        # (the full preset's held_out of 2,000 with 64 walkers failed only at evaluation, on a GPU, in session 28)
        for field, n in (("pool", self.pool), ("held_out", self.held_out * len(self.tasks))):
            if n % (self.walkers * len(self.tasks)):
                raise ValueError(f"train_skills preset {self.name!r}: {field} must give a multiple of walkers x tasks "
                                 f"({self.walkers} x {len(self.tasks)}) states, got {n}")


PRESETS = {
    "smoke": Preset("smoke", ("KeyCorridorGoal-S3R3",), 8, 64,
                    A2CConfig(n_envs=8, updates_per_chunk=10), 2, CriticConfig(batch=8, updates_per_chunk=5), 2,
                    held_out=64, results="runs/skills/smoke/results", size=7,  # held-out pool = training pool's shape
                    critic_hidden=16),
    # critics of 16 hidden units on the CPU: both critic bars met, the learned SMDP step 1.4x faster
    # (docs/BENCHMARKS.md, session 21); the GoTo network keeps 32 (16 missed the GoTo bar, session 20)
    "cpu": Preset("cpu", TASKS, 16, 16 * 8 * 16, A2CConfig(n_envs=16, updates_per_chunk=250), 24,
                  CriticConfig(batch=32, updates_per_chunk=50, lr=3e-3), 36, held_out=2000, critic_hidden=16),
    "full": Preset("full", TASKS, 64, 64 * 8 * 16, A2CConfig(n_envs=64, updates_per_chunk=250), 40,
                   CriticConfig(batch=128, updates_per_chunk=100, lr=3e-3), 40, held_out=2048),
}


@functools.lru_cache(maxsize=None)
def _jitted(learner):
    """Compiled init / chunk / walker step of a learner (a frozen dataclass), once per process."""
    return jax.jit(learner.init), jax.jit(learner.chunk), compiled(learner.sampler)[1]


def skill_mesh(devices: int | None, batch: int):
    """The mesh of a skill learner: its env batch split over as many of `devices` as divide it."""
    n = len(jax.local_devices()) if devices is None else devices
    return shard.mesh(n, envs=shard.env_devices(n, batch)) if n > 1 else None


def train_goto(p: Preset, out: pathlib.Path, key, stop_after: int | None = None, devices: int | None = None):
    """The GoTo skills by A2C (resumes); `stop_after` ends after that many chunks in all."""
    lib = default_library()
    sampler = StartSampler(p.tasks, p.walkers, p.pool, size=p.size)
    a2c = A2C(p.a2c, SkillNet(goto_ids(lib), shared=p.shared), sampler, skill_mesh(devices, p.a2c.n_envs))
    init_fn, chunk_fn, step = _jitted(a2c)
    config = {"preset": p.name, "tasks": p.tasks, "walkers": p.walkers, "pool": p.pool,
              "a2c": dataclasses.asdict(p.a2c), "chunks": p.goto_chunks, "shared": p.shared}
    run = Run(out / ("goto" if p.shared else "goto_per_skill"), config)
    k_pool, k_init = jax.random.split(key)
    init = lambda: init_fn(k_init, filled(sampler, k_pool, step))
    rec = lambda m: {"success": float(m["successes"] / max(m["episodes"], 1)), "entropy": float(m["entropy"]),
                     "aux": float(m["aux"]), "steps": float(m["steps"])}
    n = p.goto_chunks if stop_after is None else min(stop_after, p.goto_chunks)
    state, hist = run_chunks(run, init, chunk_fn, n, f"GoTo A2C ({p.name})", rec, p.goto_chunks)
    run.close()
    return a2c, state, hist


def critic_trainer(p: Preset, policy, passable: str = "learned", devices: int | None = None,
                   achieved: str = "start", colour_match: bool = True, per_skill: bool = False) -> CriticTrainer:
    critics = LearnedCritics(default_library(), passable=passable, achieved=achieved, colour_match=colour_match,
                             per_skill=per_skill, hidden=p.critic_hidden)
    return CriticTrainer(p.critic, critics, policy, StartSampler(p.tasks, p.walkers, p.pool, size=p.size),
                         skill_mesh(devices, p.critic.batch))


def compile_ahead(ct: CriticTrainer, key):
    """The critic phase's chunk and the held-out measurement, compiled in the background (`run.Ahead`)
    while the GoTo phase runs: (chunk, measure program). Only without a device mesh (the executables are
    compiled for unsharded arguments)."""
    from experiments.skill_metrics import measure_ahead

    if ct.mesh is not None:
        return None, None
    starts = jax.eval_shape(ct.sampler.init, key)
    pp = jax.eval_shape(ct.policy.net.init, key)
    chunk = Ahead(_jitted(ct)[1], jax.eval_shape(ct.init, key, starts, pp))
    return chunk, measure_ahead(ct.policy, ct.critics, pp, jax.eval_shape(ct.critics.init, key), starts.pool)


def train_critics(p: Preset, out: pathlib.Path, key, ct: CriticTrainer, policy_params, chunk_fn=None):
    """The critics by policy evaluation of `ct.policy` with `policy_params` (resumes); `chunk_fn`: the
    chunk compiled ahead (`compile_ahead`), else `ct`'s jitted one."""
    critics = ct.critics
    net = {"gamma": critics.gamma, "features": critics.features, "hidden": critics.hidden,
           "shared_passable": critics.shared_passable}
    # an option enters the config only where it differs from what folders written before it hold, so those
    # folders keep resuming as they were
    net.update({f: getattr(critics, f) for f, old in BEFORE_OPTIONS.items() if getattr(critics, f) != old})
    # likewise a CriticConfig field added later enters only where it differs from its default
    critic = {k: v for k, v in dataclasses.asdict(p.critic).items() if not (k in CRITIC_ADDED and v == CRITIC_ADDED[k])}
    run = Run(out / "critics", {"preset": p.name, "tasks": p.tasks, "critic": critic,
                                "chunks": p.critic_chunks, "goto_chunks": p.goto_chunks, "net": net})
    init_fn, jitted_chunk, step = _jitted(ct)
    k_pool, k_init = jax.random.split(key)
    init = lambda: init_fn(k_init, filled(ct.sampler, k_pool, step), policy_params)
    rec = lambda m: {"loss": float(m["loss"]), "mae": np.asarray(m["mae"]).tolist()}
    state, hist = run_chunks(run, init, chunk_fn or jitted_chunk, p.critic_chunks, f"critics ({p.name})", rec)
    run.close()
    return state, hist


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", choices=tuple(PRESETS), default=None, help="smoke (CI), cpu (CPU default), full")
    ap.add_argument("--out", default=None, help="checkpoint folder (default runs/skills/<preset>)")
    ap.add_argument("--results", default=None, help="where metrics and figures go (default: the preset's)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--devices", type=int, default=None,
                    help="local devices to split each update's env batch over (default: all)")
    ap.add_argument("--goto-net", choices=("shared", "per-skill"), default="shared",
                    help="one GoTo network conditioned on the skill, or one network per skill")
    ap.add_argument("--achieved", choices=("start", "any"), default="start",
                    help="where a skill with a final action (Drop) counts as already achieved: at the agent's "
                         "pose (start, as the oracle reads it) or at any reachable pose (any: before session 12)")
    ap.add_argument("--passable", choices=("learned", "given"), default="given",
                    help="the critics' passable map: the motion rule read off the observation (given, the "
                         "default since session 13), or learned")
    ap.add_argument("--negative-map", action=argparse.BooleanOptionalAction, default=True,
                    help="critics also learn, from every return of 0, that no reachable pose achieves or launches "
                         "the skill (CriticConfig.negative_coef = 1; on by default, --no-negative-map for off)")
    ap.add_argument("--negative-norm", choices=NEGATIVE_NORMS, default="per_skill",
                    help="the negative map loss as each skill's own mean (per_skill, the default since session "
                         "19: rare failures of one skill weigh as much as another's), or one mean over all "
                         "(state, skill) pairs (pooled, the critics before it)")
    ap.add_argument("--colour-match", action=argparse.BooleanOptionalAction, default=True,
                    help="the critics' cells also embed whether they have the carried object's colour "
                         "(LearnedCritics.colour_match: a key opens the door of its colour; on by default since "
                         "session 18, --no-colour-match for the critics before it)")
    ap.add_argument("--critic-net", choices=("shared", "per-skill"), default="shared",
                    help="one critic network with a head per skill, or one network per skill (needs --passable given)")
    ap.add_argument("--critic-hidden", type=int, default=None,
                    help="the critics' hidden width (LearnedCritics.hidden; default: the preset's); the GoTo network "
                         "keeps its own")
    ap.add_argument("--critic-chunks", type=int, default=None,
                    help="critic training chunks (default: the preset's; e.g. a reduced comparison of --critic-net)")
    ap.add_argument("--only", choices=("goto", "export", "all"), default="all",
                    help="goto: stop after the GoTo phase; export: train (or resume) and save the networks, "
                         "without the held-out evaluation")
    a = ap.parse_args(argv)
    p = PRESETS[a.preset or ("cpu" if jax.default_backend() == "cpu" else "full")]
    p = dataclasses.replace(p, shared=a.goto_net == "shared")
    if a.critic_chunks is not None:
        if a.critic_chunks < 1:
            raise SystemExit(f"--critic-chunks must be >= 1, got {a.critic_chunks}")
        p = dataclasses.replace(p, critic_chunks=a.critic_chunks)
    if a.critic_hidden is not None:
        if a.critic_hidden < 1:
            raise SystemExit(f"--critic-hidden must be >= 1, got {a.critic_hidden}")
        p = dataclasses.replace(p, critic_hidden=a.critic_hidden)
    if a.critic_net == "per-skill" and a.passable != "given":
        raise SystemExit("--critic-net per-skill needs --passable given (one passable map per network is not built)")
    if a.negative_map:
        p = dataclasses.replace(p, critic=dataclasses.replace(p.critic, negative_coef=1.0))
    p = dataclasses.replace(p, critic=dataclasses.replace(p.critic, negative_norm=a.negative_norm))
    out = pathlib.Path(a.out or f"runs/skills/{p.name}")
    results = pathlib.Path(a.results) if a.results else (out / "results" if a.out and p.name == "smoke"
                                                         else ROOT / p.results)
    meta = {**runinfo.meta("flax", "optax", "orbax-checkpoint"), "preset": p.name, "reduced": p.name != "full",
            "command": " ".join(["python -m experiments.train_skills", *(argv if argv is not None else sys.argv[1:])])}
    print(f"train_skills preset={p.name}{' (REDUCED)' if p.name != 'full' else ''} on {meta['backend']}",
          file=sys.stderr)
    t0 = time.perf_counter()
    key = jax.random.PRNGKey(a.seed)
    lib = default_library()
    ct = critic_trainer(p, LearnedPolicy(lib, SkillNet(goto_ids(lib), shared=p.shared)), a.passable, a.devices,
                        a.achieved, a.colour_match, a.critic_net == "per-skill")
    chunk_ahead, measure_fn = compile_ahead(ct, key) if a.only != "goto" else (None, None)
    a2c, gs, ghist = train_goto(p, out, jax.random.fold_in(key, 0), devices=a.devices)
    t_goto = time.perf_counter() - t0
    if a.only == "goto":
        return ghist
    cs, chist = train_critics(p, out, jax.random.fold_in(key, 1), ct, gs.params, chunk_ahead)
    policy = LearnedPolicy(lib, a2c.net, gs.params)
    t_critics = time.perf_counter() - t0 - t_goto
    from experiments.skill_metrics import evaluate, figures, measurer, training_thresholds

    measure = measurer(policy, ct.critics, cs.params, measure_fn)
    lo, hi = training_thresholds(policy, ct.critics, cs.params, cs.starts.pool, measure=measure)
    if a.only == "export":
        save_skills(out, gs.params, ct.critics, cs.params, lo, hi)
        return chist
    metrics = evaluate(p, policy, ct.critics, cs.params, jax.random.fold_in(jax.random.PRNGKey(10_000), a.seed),
                       lo, hi, measure)
    t_eval = time.perf_counter() - t0 - t_goto - t_critics
    save_skills(out, gs.params, ct.critics, cs.params, lo, hi)
    # training times from the histories: a resumed phase reports the time it took when it ran
    meta.update(wall_s=time.perf_counter() - t0, goto_s=sum(h["seconds"] for h in ghist),
                critics_s=sum(h["seconds"] for h in chist), eval_s=t_eval, invocation_goto_s=t_goto,
                invocation_critics_s=t_critics)
    results.mkdir(parents=True, exist_ok=True)
    write_json(results / "metrics.json", {**meta, **metrics, "goto_curve": ghist, "critic_curve": chist})
    figures(results, metrics, ghist, chist, p.name)
    print(f"wrote {results}/metrics.json ({meta['wall_s']:.0f} s)", file=sys.stderr)
    return metrics


if __name__ == "__main__":
    main()
