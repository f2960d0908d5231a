"""VFS + Double DQN on the maze tasks (paper §5, Tables 1 and 2): train, evaluate, write the tables.

    python -m experiments.train_maze [--preset smoke|cpu|full] [--tasks ...] [--critics learned|oracle]
                                     [--policies learned|oracle] [--skills DIR] [--out DIR] [--seeds N]

For each task, the seeds (x the preset's hyper-parameter sweep) train in one vmapped, compiled run
(`vfs_jax.rl.ddqn`), chunk by chunk with a progress bar and an orbax checkpoint after every chunk
(re-running the command resumes). The sweep config with the best success on validation layouts is
reported on 20 held-out layouts x the seeds (App. A.1). Zero-shot transfer (Table 2) evaluates the
policies trained on the source task (KeyCorridorGoal-S6R3) on the target tasks with no updates.
Writes `<results>/table1.{json,md}`, `table2.{json,md}`, `sweep.json` and a learning-curve PNG per
task once every task is done (`<results>/partial/` after each task until then); `smoke` writes under
runs/, never over results/. Learned critics or policies come from a `train_skills` folder (`--skills`,
default runs/skills/<preset>; trained there first when missing), and their tables go to
`<results>/learned/` (both learned) or `<results>/critics-<c>_policies-<p>/`, beside the oracle rows.
With the learned critics the critic gate is on, and with it the DDQN's exact no-op targets at states augmented
with probability 0.3 (`noop_options`); other choices of those get a suffixed folder of their own. A baseline
(`--repr`) runs the same gated skills: its gate and no-op targets read the critics apart from its input
(`Trainer.critics`; not augmented, as its replay holds no Z(s)).
"""

import argparse
import dataclasses
import functools
import gc
import pathlib
import shutil
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

import envs.maze as M
from experiments import maze_jobs, runinfo
from experiments import maze_reprs as R
from experiments.maze_tables import (
    NOOP_EVAL,
    NOOP_VARIANTS,
    RMS_EPS,
    merged_rows,
    noop_changes,
    noop_defaults,
    write_outputs,
)
from vfs_jax import shard
from vfs_jax.repr import OracleCritics
from vfs_jax.rl import evaluate as E
from vfs_jax.rl.ddqn import DDQNConfig, HParams, Trainer
from vfs_jax.rl.plateau import Plateau
from vfs_jax.run import Run
from vfs_jax.skills import OraclePolicy, available, default_library

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAPER = runinfo.paper_tables()
TABLE1 = ("MultiRoom-N2-S4", "MultiRoom-N4-S5", "MultiRoom-N6", "MultiRoom-N10-S4", "KeyCorridor-S3R3",
          "KeyCorridor-S6R3", "KeyCorridorGoal-S3R3", "KeyCorridorGoal-S6R3")
PAPER_COL = {"MultiRoom-N2-S4": "MR2", "MultiRoom-N4-S5": "MR4", "MultiRoom-N6": "MR6", "MultiRoom-N10-S4": "MR10",
             "KeyCorridor-S3R3": "KC3", "KeyCorridor-S6R3": "KC7", "KeyCorridorGoal-S3R3": "KC3",
             "KeyCorridorGoal-S6R3": "KC7"}
CRITICS = ("learned", "oracle")
POLICIES = ("learned", "oracle")


@dataclasses.dataclass(frozen=True)
class Preset:
    name: str
    tasks: tuple[str, ...]
    seeds: int
    ddqn: DDQNConfig
    chunks: int
    eval_every: int  # chunks between learning-curve evaluations
    curve_cap: int  # decision cap of a learning-curve evaluation episode (final evaluations use the full budget)
    layouts: int  # held-out evaluation layouts per task (App. A.1: 20)
    sweep: tuple[dict, ...]  # HParams values; the best on validation layouts is reported
    transfer: tuple[str, tuple[str, ...]] | None  # (source task, target tasks)
    results: str  # where the tables go
    schedule: tuple[tuple[str, int, int], ...] = ()  # (task, chunks, eps_decay_iters) overrides per task
    task_hp: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = ()  # (task, ((HParams key, value), ...))
    stop: Plateau | None = None  # end a task's training early on a learning-curve plateau (None: all chunks)

    def for_task(self, task: str) -> "Preset":
        """This preset with the task's own training length, exploration schedule and HParams values, where it has
        them; a value the sweep varies (`--sweep`) stays swept."""
        sched = {name: (chunks, decay) for name, chunks, decay in self.schedule}
        over = dict(dict(self.task_hp).get(task, ()))
        if task in sched:
            over = {"eps_decay_iters": sched[task][1], **over}
        if task not in sched and not over:
            return self
        over = {k: v for k, v in over.items() if len({c[k] for c in self.sweep}) == 1}
        sweep = tuple({**c, **over} for c in self.sweep)
        return dataclasses.replace(self, chunks=sched.get(task, (self.chunks,))[0], sweep=sweep, schedule=(),
                                   task_hp=())

    def without_task_hp(self, keys) -> "Preset":
        """This preset with no per-task value for `keys` (the ones a `--sweep` sets for every task)."""
        hp = tuple((t, tuple((k, v) for k, v in kv if k not in keys)) for t, kv in self.task_hp)
        return dataclasses.replace(self, task_hp=hp)


# The cpu preset's config, fixed by the sweeps recorded so far: a first 4-config cpu run (lr 2.5e-4 / 1e-3 x
# gamma 0.9 / 0.99, results/maze_sweep4, MultiRoom N2 and N4) chose lr 1e-3 with gamma 0.99 unstable; the 2-config
# runs after it (gamma 0.9 / 0.95; results/maze/sweep.json, results/maze/learned/sweep.json) scored gamma 0.95 at
# least as high on validation layouts on every task with the learned skills (KeyCorridorGoal-S6R3: 1.0 vs 0.5),
# and with the oracle skills above 0.9 on MultiRoom-N10-S4 (1.0 vs 0.6) and within 0.04 of it elsewhere. So the
# cpu preset spends its compute on the 5 seeds of that one config; `--sweep gamma` runs the 2-config sweep.
SWEEP_CPU = tuple({"lr": 1e-3, "gamma": g, "eps_decay_iters": 1000, "target_period": 500} for g in (0.9, 0.95))
_ONE = tuple(c for c in SWEEP_CPU if c["gamma"] == 0.95)
# The 7x7 KeyCorridors need more exploration than 20 chunks with epsilon falling over 1,000 iterations give
# (oracle VFS 0.07 on KeyCorridor-S3R3): with 60 chunks and epsilon over 6,000 iterations, 2 seeds of
# lr 1e-3 / gamma 0.9 reached 1.00 by chunk 35 (`docs/BENCHMARKS.md`, session 11). They are cheap to train.
# MultiRoom-N6 / N10-S4 with learned skills: 20 chunks / 1,000 iterations left 2 and 3 of 4 runs near 0 training
# success (0.50 each); 40 chunks with epsilon over 4,000 iterations gave 1.00, SPL 0.99 / 0.98 (3 of 4 and 4 of 4
# runs at 1.00 on MR10 / MR6; results/maze/learned, session 17). KeyCorridorGoal-S6R3 with 5 seeds (session 21):
# 0.44 after 20 chunks / 1,000 iterations (seeds at 0.00-0.45 on the curve layouts), 0.85 after 40 / 4,000 (four
# of five seeds at 0.8-1.0); so the 16x16 KeyCorridors take the longer schedule too.
# Every preset draws a random skill after a no-op (DDQNConfig.explore_noop, session 23): with it all five seeds
# learned KC7 (0.97 against 0.85) and MultiRoom-N10-S4 (1.00 against 0.80), where one seed in five had stayed in
# greedy no-op loops without reward (`experiments.replay_probe`); `--no-explore-noop` is the paper's plain rule.
# Per-task values from the session-24 sweeps (`--seeds 2 --sweep 'target_period=100,500;gamma=0.9,0.95'`,
# results/maze/sweep_s24): a greedy pick that cannot run is a self-loop Z' = Z whose DDQN target is gamma times its
# own value, so an overestimated no-op shrinks only by gamma per target update; with 500-iteration periods the
# greedy ball-KeyCorridor-S3R3 policy still looped at test. Validation success, gamma 0.9 / tp 100 first:
# KeyCorridor-S3R3 1.0, 1.0 (gamma 0.95 / tp 100), 1.0 (0.9 / 500), 0.225 (0.95 / 500, the preset before);
# KeyCorridorGoal-S6R3 0.775, 1.0, 1.0, 0.975. The 16x16 ball task KeyCorridor-S6R3 keeps 0.95 / 500: with 5 seeds
# at 0.9 / 100 it read 0.37 (results/maze/s24), at 0.95 / 100 its curve layouts read 0-0.8 at chunk 40
# (results/maze/s24_g95), against 0.86 at 0.95 / 500 (results/maze/learned).
_TASK_HP = (("KeyCorridor-S3R3", (("gamma", 0.9), ("target_period", 100))),
            ("KeyCorridorGoal-S6R3", (("target_period", 100),)))
# The 16x16 ball task KeyCorridor-S6R3 trains 60 chunks with epsilon still over 4,000 iterations: 5 seeds read 0.86
# after 40 (results/maze/learned) and 0.95 after 60 (results/maze/s25_kc6_60, session 25).
_LONG = tuple((t, 60, 6000) for t in ("KeyCorridor-S3R3", "KeyCorridorGoal-S3R3")) + tuple(
    (t, 40, 4000) for t in ("MultiRoom-N6", "MultiRoom-N10-S4", "KeyCorridorGoal-S6R3")) + (
    ("KeyCorridor-S6R3", 60, 4000),)
# Every seed at >= 0.95 on the learning-curve layouts at three evaluations in a row once epsilon has decayed: it
# stopped MultiRoom-N2-S4 at chunk 10 of 20, N4-S5 at 12 of 20, N6 at 26 of 40, KC7 at 34 of 40 with the rows
# unchanged (results/maze/s26, session 26).
_STOP = Plateau(0.95, 3)
# The full preset is the cpu preset's learner and schedule for every run, with a 4-config sweep (lr x gamma)
# beside the 5 seeds: the best config on validation layouts is reported. Its earlier learner (256 envs, 2 updates
# of 256 per iteration, 25 chunks: 8x fewer sampled transitions per collected one and a third of the updates) read
# KC7 0.39 and KeyCorridor-S3R3 0.02 on one H100 (results/gpu_s28, session 28), where the cpu learner reads 0.99 /
# 1.00; the GPU's advantage is the 20 runs vmapped in one call, not a larger batch per run.
_SWEEP_FULL = tuple({"lr": lr, "gamma": g, "eps_decay_iters": 1000, "target_period": 500}
                    for lr in (2.5e-4, 1e-3) for g in (0.9, 0.95))
PRESETS = {
    "smoke": Preset("smoke", ("KeyCorridorGoal-S3R3",), 2,
                    DDQNConfig(n_envs=16, iters_per_chunk=20, buffer_size=4096, batch_size=64, learning_starts=128,
                               hidden=(64, 64, 64), explore_noop=True),
                    chunks=2, eval_every=1, curve_cap=40, layouts=4,
                    sweep=({"lr": 1e-3, "gamma": 0.9, "eps_decay_iters": 20, "target_period": 20},),
                    transfer=("KeyCorridorGoal-S3R3", ("MultiRoom-N2-S4",)), results="runs/maze/smoke"),
    "cpu": Preset("cpu", TABLE1, 5,
                  DDQNConfig(n_envs=32, iters_per_chunk=200, buffer_size=50_000, batch_size=128, learning_starts=2000,
                             updates_per_iter=4, explore_noop=True),
                  chunks=20, eval_every=2, curve_cap=200, layouts=20, sweep=_ONE,
                  transfer=("KeyCorridorGoal-S6R3", ("MultiRoom-N4-S5", "MultiRoom-N10-S4")), results="results/maze",
                  schedule=_LONG, task_hp=_TASK_HP, stop=_STOP),
}
# full: the cpu preset with the 4-config sweep (the cpu sweeps' target period on the KeyCorridors; gamma stays swept),
# ending a task once the seeds of one config hold (session 30's H100 run, with every run required, ended none early);
# with --devices N its 20 runs spread over the GPUs
PRESETS["full"] = dataclasses.replace(PRESETS["cpu"], name="full", sweep=_SWEEP_FULL,
                                      stop=dataclasses.replace(_STOP, scope="config"))


SWEEP_KEYS = {"lr": float, "gamma": float, "eps_decay_iters": int, "target_period": int}  # HParams' fields, typed
assert set(SWEEP_KEYS) == {f.name for f in dataclasses.fields(HParams)}, "SWEEP_KEYS must name every HParams field"


def _sweep_parts(spec: str):
    """(part, KEY, '=' or '', values) for each `;`-separated part of a `--sweep` spec."""
    for part in (x for x in spec.split(";") if x.strip()):
        key, eq, values = part.partition("=")
        yield part, key.strip(), eq, values


def sweep_keys(spec: str) -> set[str]:
    """The HParams keys a `--sweep KEY=...` spec sets."""
    return {key for _, key, _, _ in _sweep_parts(spec)}


def sweep_grid(spec: str, base: tuple[dict, ...]) -> tuple[dict, ...]:
    """`KEY=V1,V2;KEY=...` -> every base config with those HParams values, the product of the lists (so a sweep
    of target period x gamma is one vmapped run); keys: SWEEP_KEYS."""
    configs = list(base)
    for part, key, eq, values in _sweep_parts(spec):
        if not eq or key not in SWEEP_KEYS:
            raise ValueError(f"--sweep: {part!r} is not KEY=V1,V2 with KEY one of {', '.join(SWEEP_KEYS)}")
        try:
            vals = [SWEEP_KEYS[key](v) for v in values.split(",") if v.strip()]
        except ValueError:
            kind = SWEEP_KEYS[key].__name__
            raise ValueError(f"--sweep: the values of {key} must be {kind}s, got {values!r}") from None
        if not vals or any(v <= 0 for v in vals):
            raise ValueError(f"--sweep: {key} needs one or more values > 0, got {values!r}")
        if key == "gamma" and any(v > 1 for v in vals):
            raise ValueError(f"--sweep: gamma must be in (0, 1], got {values!r}")
        configs = [{**c, key: v} for c in configs for v in vals]
    return tuple(configs)


def choose_config(success, spl) -> int:
    """The index of the best validation success, the higher SPL among equal successes, then the first."""
    return max(range(len(success)), key=lambda i: (success[i], spl[i], -i))


def _hp_grid(sweep, seeds):
    """HParams stacked over (config, seed), config-major; and the config index of each run."""
    rows = [c for c in sweep for _ in range(seeds)]
    hp = HParams(**{k: jnp.asarray([r[k] for r in rows], jnp.int32 if kind is int else jnp.float32)
                    for k, kind in SWEEP_KEYS.items()})
    return hp, np.repeat(np.arange(len(sweep)), seeds)


@functools.lru_cache(maxsize=None)
def _reset_batch(task: str):
    return jax.jit(M.make(task).reset_batch, static_argnums=1)


@functools.lru_cache(maxsize=None)
def _optimal(task: str):
    env = M.make(task)
    return jax.jit(lambda s: E.optimal(env, s))


def _layouts(env, key, n):
    """`n` layouts of `env` (one compiled reset per task and size: a smoke run compiled it five times)."""
    return _reset_batch(env.name)(key, n)


@functools.lru_cache(maxsize=None)
def _skills(skills_dir: str):
    from vfs_jax.skills.bundle import load_skills

    return load_skills(skills_dir)


def release_compiled():
    """Drop every compiled program (this module's per-task trainers and jax's caches) once a task's rows are
    written. XLA:CPU maps each executable's code into the process: the whole cpu preset in one process held eight
    tasks' programs and hit the kernel's map limit (vm.max_map_count 65,530) at its last task, 2 h 12 min in
    (LLVM "Cannot allocate memory", session 28)."""
    _compiled.cache_clear()
    jax.clear_caches()
    gc.collect()


def fingerprint(tree) -> str:
    """A short hash of a pytree's arrays (part of a run's config, so a DDQN checkpoint is never resumed
    over other skills or another encoder)."""
    import hashlib

    return hashlib.sha1(b"".join(np.asarray(x).tobytes() for x in jax.tree.leaves(tree))).hexdigest()[:12]


@functools.lru_cache(maxsize=None)
def skills_fingerprint(skills_dir: str) -> str:  # once per folder and process: the meta and every task's config
    sk = _skills(skills_dir)
    return fingerprint((sk.policy.params, sk.critic_params, sk.lo, sk.hi))


@functools.lru_cache(maxsize=None)
def _compiled(task: str, cfg: DDQNConfig, critics: str = "oracle", policies: str = "oracle", skills_dir: str = "",
              mesh=None, repr_dir: str = "", rep: R.Repr = R.VFS):
    """The trainer of a task and its jitted, vmapped init / chunk (built once per process). With a mesh whose
    env axis has several devices, each run's env groups are split over it and its runs over the run axis.
    `rep`: what the DDQN reads (`maze_reprs`); `repr_dir`: its offline encoder (`train_repr --out`)."""
    lib = default_library()
    embed, eparams, policy = OracleCritics(lib), (), OraclePolicy(lib)
    if "learned" in (critics, policies):
        sk = _skills(skills_dir)
        if critics == "learned":
            embed, eparams = sk.embed()
        if policies == "learned":
            policy = sk.policy
    z_embed, z_params = embed, eparams  # the skills' critics: Z(s), or the gate's reading apart from a baseline
    embed, eparams = rep.build(embed, eparams, repr_dir)
    gate_lo = None
    if cfg.critic_gate or cfg.action_mask:  # the learned critics' fitted thresholds; exact values: V > 0
        gate_lo = tuple(float(x) for x in _skills(skills_dir).lo) if critics == "learned" else (0.0,) * len(lib)
    split = mesh is not None and mesh.shape[shard.ENVS] > 1
    gate_hi = None  # the critics' fitted "achieved" thresholds; exact values: V = gamma ** 0
    if cfg.noop_achieved:
        gate_hi = (1.0,) * len(lib)
        if critics == "learned":  # hi <= lo: no "achieved" class was fitted (Drop(ball)), so none is read
            sk = _skills(skills_dir)
            gate_hi = tuple(float(h) if h > lo else float("inf") for lo, h in zip(sk.lo, sk.hi, strict=True))
    apart = dict(critics=z_embed, critic_params=z_params) if cfg.critic_gate and not rep.input_has_z else {}
    trainer = Trainer(cfg, M.make(task), embed, policy, lib, eparams, gate_lo, mesh if split else None, gate_hi,
                      **apart)
    vmap = functools.partial(jax.vmap, spmd_axis_name=shard.AXIS) if split else jax.vmap
    return trainer, jax.jit(vmap(trainer.init)), jax.jit(vmap(trainer.chunk)), {}


class TaskRun:
    """One task's vmapped training (all configs x seeds) and its evaluations."""

    def __init__(self, preset: Preset, task: str, out: pathlib.Path, base_seed: int, devices: int | None = None,
                 critics: str = "oracle", policies: str = "oracle", skills_dir: str = "", repr_dir: str = "",
                 rep: R.Repr = R.VFS):
        preset = preset.for_task(task)
        self.p, self.task = preset, task
        self.env = M.make(task)
        n_dev = len(jax.local_devices()) if devices is None else devices
        self.mesh = shard.mesh(n_dev, envs=shard.env_devices(n_dev, preset.ddqn.env_shards))
        self.trainer, self.init, self.chunk, self._evals = _compiled(task, preset.ddqn, critics, policies, skills_dir,
                                                                     self.mesh, repr_dir, rep)
        hp, cfg_of_run = _hp_grid(preset.sweep, preset.seeds)
        self.n_real = len(cfg_of_run)  # runs past n_real are padding for the device mesh, never reported
        self.hp = shard.put(shard.pad(hp, self.n_real, self.mesh), self.mesh)
        self.cfg_of_run = np.concatenate([cfg_of_run, np.full(shard.padded(self.n_real, self.mesh) - self.n_real, -1)])
        self.n_runs = len(self.cfg_of_run)
        self.key = jax.random.fold_in(jax.random.PRNGKey(base_seed), TABLE1.index(task) if task in TABLE1 else 99)
        config = {"preset": preset.name, "task": task, "ddqn": dataclasses.asdict(preset.ddqn),
                  "sweep": list(preset.sweep), "seeds": preset.seeds, "chunks": preset.chunks, "base_seed": base_seed,
                  "critics": critics, "policies": policies}
        if "learned" in (critics, policies):
            config["skills"] = skills_fingerprint(skills_dir)
        if repr_dir:
            config["encoder"] = fingerprint(R.load_encoder(repr_dir, rep.standardize)[2])
        if rep.name != "vfs":
            config.update(repr=rep.name, repr_dim=rep.dim)
        if rep.standardize:
            config["repr_standardize"] = True
        self.run = Run(out / task, config, defaults={"ddqn": dataclasses.asdict(DDQNConfig())})

    def _eval_fn(self, env, mask=False):
        """One compiled evaluation per env and decision-time mask: all runs' params, any layouts, eps, cap, allowed
        skills and no-op rule traced (each compile of the learned skills' evaluation costs tens of seconds)."""
        if (env.name, mask) not in self._evals:
            tr = dataclasses.replace(self.trainer, env=env)
            if mask:
                tr = dataclasses.replace(tr, cfg=dataclasses.replace(tr.cfg, action_mask=True))
            self._evals[env.name, mask] = jax.jit(jax.vmap(
                lambda p, layouts, k, eps, cap, allowed, rule: E.episodes(tr, p, layouts, k, eps, cap, allowed, rule),
                in_axes=(0, None, 0, None, None, None, None)))
        return self._evals[env.name, mask]

    def _eval(self, env, layouts, salt, eps, cap=None, skills="all", after_noop=False, mask=False):
        """`skills`: "all" (the library) or "target" (only `env`'s own skills: Table 2's protocol); `after_noop`:
        a random skill after a no-op (`E.episodes`); `mask`: pick only skills the critics read as runnable (the
        action-mask rule at decision time, for a policy trained with or without it; diagnostics)."""
        keys = jax.random.split(jax.random.fold_in(self.key, salt), self.n_real)
        keys = shard.put(shard.pad(keys, self.n_real, self.mesh), self.mesh)
        allowed = jnp.asarray(available(self.trainer.library, env.objects) if skills == "target"
                              else (True,) * len(self.trainer.library))
        out = self._eval_fn(env, mask)(self.state.params, layouts, keys, jnp.float32(eps),
                                       jnp.int32(cap or env.max_steps), allowed, jnp.bool_(after_noop))
        return jax.device_get(out)

    def train(self, stop_after: int | None = None):
        """Train (or resume) to the preset's chunk count; `stop_after` ends early after that many chunks in
        all (what an interruption at a chunk boundary leaves behind)."""
        keys = shard.pad(jax.random.split(jax.random.fold_in(self.key, 0), self.n_real), self.n_real, self.mesh)
        keys = shard.put(keys, self.mesh)
        state, history = self.run.resume(lambda: self.init(keys, self.hp))
        curve_layouts = _layouts(self.env, jax.random.fold_in(self.key, 1), self.p.layouts)
        end = self.p.chunks if stop_after is None else min(stop_after, self.p.chunks)
        bar = tqdm(range(len(history), end), initial=len(history), total=self.p.chunks,
                   desc=f"{self.task} ({self.p.name})", leave=True, file=sys.stderr)
        for c in bar:
            if self.plateaued(history):
                break
            t_chunk = time.perf_counter()
            state, m = self.chunk(state, self.hp)
            m = jax.device_get(m)
            Run.check_finite(m, c)
            m = jax.tree.map(lambda x: np.asarray(x)[: self.n_real], m)
            rec = {"chunk": c + 1, "transitions_per_run": (c + 1) * self.p.ddqn.iters_per_chunk * self.p.ddqn.n_envs,
                   "train_success": (m["successes"] / np.maximum(m["episodes"], 1)).tolist(),
                   "loss": m["loss"].tolist(), "updates": m["updates"].tolist()}
            if (c + 1) % self.p.eval_every == 0 or c + 1 == self.p.chunks:
                self.state = state
                ev = self._eval(self.env, curve_layouts, 2, 0.05, self.p.curve_cap)
                rec["eval_success"] = np.asarray(ev["success"])[: self.n_real].mean(axis=1).tolist()
            rec["seconds"] = time.perf_counter() - t_chunk  # kept in the checkpoint: train_s spans resumed calls
            history.append(rec)
            self.run.save(c + 1, state, history)
            bar.set_postfix(train_succ=f"{np.mean(rec['train_success']):.2f}", loss=f"{np.mean(rec['loss']):.3g}")
        bar.close()
        self.state, self.history = state, history
        if self.plateaued(history) and len(history) < self.p.chunks:
            who = "every run" if self.p.stop.scope == "all" else "every seed of one config"
            print(f"{self.task}: stopped at chunk {len(history)} of {self.p.chunks} ({who} >= "
                  f"{self.p.stop.success} on the curve layouts at {self.p.stop.patience} evaluations after epsilon's "
                  "decay)", file=sys.stderr)
        return self

    def plateaued(self, history) -> bool:
        """The preset's stop rule holds on `history` (`Plateau`; evaluations count from the chunk at which every
        config's epsilon has decayed)."""
        if self.p.stop is None:
            return False
        decay = max(int(c["eps_decay_iters"]) for c in self.p.sweep)
        first = -(-decay // self.p.ddqn.iters_per_chunk)
        return self.p.stop.reached(history, first, self.cfg_of_run[: self.n_real])

    @property
    def train_s(self) -> float:
        """Seconds of training over every chunk of the history, whichever call ran it (chunks and their
        learning-curve evaluations; the first chunk of each call includes its compile)."""
        return float(sum(h.get("seconds", 0.0) for h in self.history))

    @property
    def timed_chunks(self) -> int:
        """How many chunks `train_s` covers (checkpoints written before chunk seconds were kept have none)."""
        return sum("seconds" in h for h in self.history)

    def best_config(self) -> int:
        """The sweep config with the best mean success on validation layouts (never the test layouts), ties
        broken by SPL there."""
        if len(self.p.sweep) == 1:
            return 0
        val = _layouts(self.env, jax.random.fold_in(self.key, 3), self.p.layouts)
        ev = self._eval(self.env, val, 4, 0.05)
        rows = [self._summary(ev, self.task, val, i) for i in range(len(self.p.sweep))]
        self.sweep_scores = [r["success"] for r in rows]
        self.sweep_spl = [r["spl"] for r in rows]
        return choose_config(self.sweep_scores, self.sweep_spl)

    def test_layouts(self, on: str):
        """The held-out test layouts of task `on` (never used in training, validation or the curves)."""
        return _layouts(M.make(on), jax.random.PRNGKey(20_000 + TABLE1.index(on)), self.p.layouts)

    def evaluate(self, on: str, cfg_index: int, eps: float, skills: str = "all", after_noop: bool = False,
                 mask: bool = False) -> dict:
        """The chosen config's seeds on the held-out test layouts of task `on` (no updates); `skills`, `after_noop`,
        `mask` as `_eval`."""
        layouts = self.test_layouts(on)
        # every run (one compiled shape); the chosen config's seeds are scored
        return self._summary(self._eval(M.make(on), layouts, 5, eps, skills=skills, after_noop=after_noop, mask=mask),
                             on, layouts, cfg_index)

    def _summary(self, ev, on: str, layouts, cfg_index: int) -> dict:
        """`E.summarize` of config `cfg_index`'s seeds in an `_eval` output on `layouts` of task `on` (padding runs,
        config -1, are never scored)."""
        runs = self.cfg_of_run == cfg_index
        opt = np.broadcast_to(np.asarray(_optimal(on)(layouts)), ev["success"][runs].shape)
        last = ev["last_skill"][runs] if "last_skill" in ev else None
        return E.summarize(ev["success"][runs], ev["steps"][runs], ev["skills"][runs], opt, last,
                           [sk.name for sk in self.trainer.library])


def skill_defaults(rep: R.Repr, critics: str | None, critic_gate: bool | None,
                   policies: str = "learned") -> tuple[str, bool]:
    """(critics, critic_gate) where the command line left them out: the learned critics wherever Z(s) is read
    (the paper's VFS) or learned skills run, gated by their thresholds for every representation, so every row
    runs the same skills (since session 36: a baseline's gate reads the critics apart from its input)."""
    critics = critics or ("learned" if rep.with_z or policies == "learned" else "oracle")
    return critics, (critics == "learned") if critic_gate is None else critic_gate


def noop_options(critic_gate: bool, targets: bool | None, augment: float | None, achieved: bool,
                 up: float, input_has_z: bool = True) -> dict:
    """The DDQN's no-op target fields (`maze_tables.NOOP_VARIANTS`) from the command line: with the critic gate
    the no-op targets by default, at augmented states where the replay holds Z(s) (`maze_tables.noop_defaults`),
    else none."""
    if targets and not critic_gate:
        raise ValueError("--noop-targets needs the critic gate (--critic-gate, the default with learned critics): "
                         "the gate is what makes a skill's outcome an exact one-step no-op")
    if augment and not input_has_z:
        raise ValueError(f"--noop-augment redraws the Z(s) in the replay; this --repr's replay holds none (its gate "
                         f"reads the critics apart), so it must be 0, got {augment}")
    out = noop_defaults(critic_gate, input_has_z)
    if targets is not None:
        out.update(noop_targets=targets, noop_augment=out["noop_augment"] if targets else 0.0)
    if achieved:
        if not out["noop_targets"]:
            raise ValueError("--noop-achieved needs the no-op targets (on with the critic gate; --no-noop-targets "
                             "turns them off)")
        out["noop_achieved"] = True
    if augment is not None:
        if not out["noop_targets"] or not 0.0 <= augment < 1.0:
            raise ValueError(f"--noop-augment needs the no-op targets (on with the critic gate) and a probability "
                             f"in [0, 1), got {augment}{'' if out['noop_targets'] else ' without them'}")
        out["noop_augment"] = augment
    if up:
        if not out["noop_augment"] or not 0.0 < up <= 1.0:
            raise ValueError(f"--noop-augment-up needs --noop-augment > 0 and a probability in (0, 1], got {up}")
        out["noop_augment_up"] = up
    return out


def noop_tags(critic_gate: bool, noop: dict, input_has_z: bool = True) -> tuple[str, ...]:
    """The results-folder suffixes of no-op target fields that differ from their default (`noop_options`)."""
    ch = noop_changes(critic_gate, noop, input_has_z)
    if "noop_targets" in ch:
        return ("noop-targets" if ch["noop_targets"] else "no-noop-targets",)
    return (("achieved",) if "noop_achieved" in ch else ()) + (
        (f"aug{ch['noop_augment']:g}",) if "noop_augment" in ch else ()) + (
        (f"up{ch['noop_augment_up']:g}",) if "noop_augment_up" in ch else ())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", choices=tuple(PRESETS), default=None,
                    help="smoke (CI), cpu (default on a CPU host), full (default on a GPU)")
    ap.add_argument("--tasks", default=None, help="comma list (default: the preset's); valid: " + ", ".join(TABLE1))
    ap.add_argument("--critics", choices=CRITICS, default=None,
                    help="Z(s) from the learned critics (the default, the paper's VFS) or the exact values (oracle); "
                         "for a baseline without Z(s), the critics its skill gate reads (default: learned with the "
                         "learned policies, else oracle)")
    ap.add_argument("--policies", choices=POLICIES, default="learned",
                    help="the skills the high level calls: learned GoTo (the default) or the BFS oracles")
    ap.add_argument("--skills", default=None,
                    help="train_skills folder of the learned critics / policies (default runs/skills/<preset>; "
                         "trained there when missing)")
    ap.add_argument("--repr", choices=R.REPRS, default="vfs",
                    help="what the DDQN reads: Z(s) (vfs), a baseline encoder trained offline (ae, cpc), one "
                         "trained with the DDQN (raw, vae, curl), or Z(s) beside one (vfs+raw|ae|vae|cpc)")
    ap.add_argument("--repr-dim", type=int, default=R.DIM,
                    help="the baseline encoder's embedding size (13: the paper's 1x; 26, 65: the size ablation)")
    ap.add_argument("--repr-dir", default=None,
                    help="train_repr folder of the encoder (default runs/repr/<repr>/<preset>; trained there when "
                         "missing)")
    ap.add_argument("--standardize-codes", action="store_true",
                    help="an offline encoder's codes (ae, cpc, vfs+ae, vfs+cpc) read standardized by their mean and "
                         "std on its training observations (train_repr writes them; a CPC code's std is 2.2-3.2, "
                         "Z(s) lies in [0, 1]); results in '<repr>_std...' folders, labelled apart")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--sweep", default="preset", metavar="preset|gamma|KEY=V1,V2[;KEY=...]",
                    help="the configs vmapped beside the seeds: the preset's (cpu: one, fixed by the recorded "
                         "sweeps; full: lr x gamma), gamma 0.9 / 0.95 at lr 1e-3 (the cpu sweeps recorded before), or "
                         "the preset's config with the product of the values given (keys: "
                         + ", ".join(SWEEP_KEYS) + "; e.g. 'target_period=100,500;gamma=0.9,0.95')")
    ap.add_argument("--out", default=None, help="checkpoint folder (default runs/maze/<preset>)")
    ap.add_argument("--results", default=None, help="where the tables go (default: the preset's; smoke: under --out)")
    ap.add_argument("--critic-gate", action=argparse.BooleanOptionalAction, default=None,
                    help="a skill whose critic value is at or below its not-runnable threshold is a one-step "
                         "no-op (DDQNConfig.critic_gate; learned skills have no oracle initiation); default: on "
                         "with learned critics, for every --repr (a baseline's gate reads the critics apart from "
                         "its input, so every row runs the same skills)")
    ap.add_argument("--action-mask", action="store_true",
                    help="ablation: the policy acts and bootstraps only over skills whose critic value is above its "
                         "not-runnable threshold (the paper's Q-net sees no mask)")
    ap.add_argument("--noop-targets", action=argparse.BooleanOptionalAction, default=None,
                    help="each sampled state also trains Q of every skill the critic gate stops there on its exact "
                         "outcome, a one-step no-op (DDQNConfig.noop_targets; needs the critic gate); default: on "
                         "with the gate (since session 35), --no-noop-targets: the earlier learner, labelled apart")
    ap.add_argument("--noop-achieved", action="store_true",
                    help="with the no-op targets: skills the critics read as already achieved get the same exact "
                         "no-op targets (the executor does not start them; DDQNConfig.noop_achieved; labelled apart)")
    ap.add_argument("--noop-augment", type=float, default=None, metavar="P",
                    help="with the no-op targets: the same exact targets also at a copy of each sampled state whose "
                         "skill values are each, with probability P, redrawn below their gate "
                         "(DDQNConfig.noop_augment); default 0.3 with the targets, another P is labelled apart")
    ap.add_argument("--layer-norm", action="store_true",
                    help="ablation: LayerNorm before each hidden ReLU of the Q-network (DDQNConfig.layer_norm)")
    ap.add_argument("--rms-eps", type=float, default=None, metavar="E",
                    help="variant: RMSProp's epsilon, inside the square root as DQN's (DDQNConfig.rms_eps; the "
                         "presets' 0.01, DQN's); results in an 'eps<E>' folder, labelled apart")
    ap.add_argument("--noop-augment-up", type=float, default=0.0, metavar="Q",
                    help="with --noop-augment: each value of the copy not redrawn below its gate is, with "
                         "probability Q, redrawn uniformly in [gate, 1] (DDQNConfig.noop_augment_up)")
    ap.add_argument("--schedule", default=None, metavar="CHUNKS:EPS_DECAY",
                    help="train every task of this call for CHUNKS chunks with epsilon decaying over EPS_DECAY "
                         "iterations (default: the preset's, e.g. cpu 20:1000, 60:6000 on the 7x7 KeyCorridors)")
    ap.add_argument("--explore-noop", action=argparse.BooleanOptionalAction, default=None,
                    help="an env's skill after a one-step no-op is random, not greedy (DDQNConfig.explore_noop; "
                         "vfs_jax/rl/explore.py); default: the preset's")
    ap.add_argument("--stop", default=None, metavar="SUCCESS:PATIENCE[:all|config]|off",
                    help="end a task's training once every run (scope all) or every seed of one config (config) "
                         "reads >= SUCCESS on the learning-curve layouts at PATIENCE evaluations in a row after "
                         "epsilon's decay (vfs_jax/rl/plateau.py); off: train every chunk; default: the preset's "
                         "(cpu 0.95:3, full 0.95:3:config; smoke off)")
    ap.add_argument("--jobs", type=int, default=1,
                    help="run the tasks as this many concurrent processes on the same device(s), one task each, "
                         "longest first (experiments/maze_jobs.py; logs in <out>/jobs/; for a GPU, which one task "
                         "leaves idle between its small kernels)")
    ap.add_argument("--devices", type=int, default=None,
                    help="local devices to spread the runs and each run's env groups (DDQNConfig.env_shards) over "
                         "(default: all)")
    a = ap.parse_args(argv)
    if a.jobs > 1:
        maze_jobs.lean_parent()
    preset = PRESETS[a.preset or ("cpu" if jax.default_backend() == "cpu" else "full")]
    try:
        rep = R.Repr(a.repr, a.repr_dim, a.standardize_codes)
    except ValueError as e:
        raise SystemExit(str(e)) from None
    if rep.name != "vfs" and preset.name == "cpu":  # issue 17's cpu preset: one seed, the row's own tasks
        preset = dataclasses.replace(preset, tasks=rep.default_tasks(preset.tasks, preset.name), seeds=1)
    if rep.online and preset.name == "cpu":  # the encoder's CNN runs in every update: 1 update per step of 32
        preset = dataclasses.replace(preset, ddqn=dataclasses.replace(preset.ddqn, updates_per_iter=1, batch_size=64))
    a.critics, a.critic_gate = skill_defaults(rep, a.critics, a.critic_gate, a.policies)
    tasks = tuple(a.tasks.split(",")) if a.tasks else preset.tasks
    if a.jobs < 1:
        raise SystemExit(f"--jobs must be >= 1, got {a.jobs}")
    bad = [t for t in tasks if t not in TABLE1]
    if bad:
        raise SystemExit(f"--tasks: unknown {bad}; valid: {', '.join(TABLE1)}")
    if a.seeds is not None:
        if a.seeds < 1:
            raise SystemExit("--seeds must be >= 1")
        preset = dataclasses.replace(preset, seeds=a.seeds)
    if a.sweep == "gamma":
        preset = dataclasses.replace(preset.without_task_hp({"gamma"}), sweep=SWEEP_CPU)
    elif a.sweep != "preset":
        try:
            grid = sweep_grid(a.sweep, preset.sweep)
        except ValueError as e:
            raise SystemExit(str(e)) from None
        preset = dataclasses.replace(preset.without_task_hp(sweep_keys(a.sweep)), sweep=grid)
    if a.schedule:
        parts = a.schedule.split(":")
        if len(parts) != 2 or not all(v.isdigit() and int(v) >= 1 for v in parts):
            raise SystemExit(f"--schedule must be CHUNKS:EPS_DECAY, two ints >= 1, got {a.schedule!r}")
        chunks, decay = (int(v) for v in parts)
        preset = dataclasses.replace(preset, schedule=tuple((t, chunks, decay) for t in tasks))
    if a.stop is not None:
        try:
            preset = dataclasses.replace(preset, stop=Plateau.parse(a.stop))
        except ValueError as e:
            raise SystemExit(str(e)) from None
    if a.critic_gate:
        preset = dataclasses.replace(preset, ddqn=dataclasses.replace(preset.ddqn, critic_gate=True))
    if a.explore_noop is not None:
        preset = dataclasses.replace(preset, ddqn=dataclasses.replace(preset.ddqn, explore_noop=a.explore_noop))
    if a.action_mask:
        if not rep.input_has_z:
            raise SystemExit(f"--repr {a.repr}: --action-mask reads Z(s), which this representation does not keep")
        preset = dataclasses.replace(preset, ddqn=dataclasses.replace(preset.ddqn, action_mask=True))
    if a.layer_norm:
        preset = dataclasses.replace(preset, ddqn=dataclasses.replace(preset.ddqn, layer_norm=True))
    if a.rms_eps is not None:
        if not a.rms_eps > 0:
            raise SystemExit(f"--rms-eps must be > 0, got {a.rms_eps}")
        preset = dataclasses.replace(preset, ddqn=dataclasses.replace(preset.ddqn, rms_eps=a.rms_eps))
    try:
        noop = noop_options(a.critic_gate, a.noop_targets, a.noop_augment, a.noop_achieved, a.noop_augment_up,
                            rep.input_has_z)
    except ValueError as e:
        raise SystemExit(str(e)) from None
    preset = dataclasses.replace(preset, ddqn=dataclasses.replace(preset.ddqn, **noop))
    if not rep.with_z and a.critics == "learned" and not a.critic_gate:
        raise SystemExit(f"--repr {a.repr}: the DDQN does not read Z(s), so --critics learned is read by the critic "
                         "gate only; drop --no-critic-gate, or pass --critics oracle (the skills' own initiation)")
    sub = "_".join(x for x in (rep.sub(a.critics, a.policies), "masked" if a.action_mask else "",
                               "ln" if a.layer_norm else "",
                               f"eps{a.rms_eps:g}" if preset.ddqn.rms_eps != RMS_EPS else "",
                               *noop_tags(a.critic_gate, noop, rep.input_has_z)) if x)
    out = pathlib.Path(a.out or f"runs/maze/{preset.name}") / sub
    results = ROOT / preset.results if not pathlib.Path(preset.results).is_absolute() else pathlib.Path(preset.results)
    if a.out and preset.name == "smoke":
        results = pathlib.Path(a.out) / "results"
    results = pathlib.Path(a.results) if a.results else results / sub
    skills_dir, repr_dir = "", ""
    if rep.offline:
        from experiments import train_repr

        repr_dir = rep.encoder_dir(preset.name, a.repr_dir)
        if not (pathlib.Path(repr_dir) / "encoder.json").exists():
            print(f"no encoder in {repr_dir}: training it (train_repr --method {rep.base} --preset {preset.name})",
                  file=sys.stderr)
            train_repr.main(["--method", rep.base, "--preset", preset.name, "--out", repr_dir, "--dim", str(rep.dim)])
        if rep.standardize:
            try:
                R.load_encoder(repr_dir, True)
            except ValueError as e:  # an encoder saved without its code stats
                raise SystemExit(str(e)) from None
    skills_s = None  # seconds this call spent training the skills first (None: they were there)
    if "learned" in (a.critics, a.policies):
        skills_dir = str(pathlib.Path(a.skills or f"runs/skills/{preset.name}"))
        if not (pathlib.Path(skills_dir) / "skills").exists():
            from experiments import train_skills

            print(f"no learned skills in {skills_dir}: training them (train_skills --preset {preset.name})",
                  file=sys.stderr)
            t_skills = time.perf_counter()
            train_skills.main(["--preset", preset.name, "--out", skills_dir, "--only", "export"])
            skills_s = time.perf_counter() - t_skills
    t_start = time.perf_counter()
    args = argv if argv is not None else sys.argv[1:]
    command = " ".join(["python -m experiments.train_maze", *args])
    meta = {**runinfo.meta("flax", "optax", "orbax-checkpoint"), "command": command, "preset": preset.name,
            "reduced": preset.name != "full", "critics": a.critics, "policies": a.policies,
            "critic_gate": a.critic_gate, "action_mask": a.action_mask, "layer_norm": a.layer_norm,
            "rms_eps": preset.ddqn.rms_eps,
            **{k: getattr(preset.ddqn, k) for k in NOOP_VARIANTS},
            "explore_noop": preset.ddqn.explore_noop,
            "skills": skills_dir or None, "skills_fingerprint": skills_fingerprint(skills_dir) if skills_dir else None,
            "repr": a.repr, "repr_dim": rep.dim, "repr_standardize": rep.standardize,
            "repr_dir": repr_dir or None, "skills_train_s": skills_s,
            "transfer_source": preset.transfer[0] if preset.transfer else None}
    print(f"train_maze preset={preset.name} ({'REDUCED, ' if preset.name != 'full' else ''}"
          f"{preset.seeds} seeds x {len(preset.sweep)} configs) on {runinfo.device_label(meta)}"
          + (f"; no-op targets, augmented {noop['noop_augment']:g}" if noop["noop_targets"] else ""), file=sys.stderr)

    meta.update(seeds=preset.seeds, layouts=preset.layouts)
    if a.jobs > 1 and len(tasks) > 1:  # the skills and encoder are in place: the children only read them
        order = maze_jobs.longest_first(tasks, lambda t: preset.for_task(t).chunks)
        summary = maze_jobs.run_jobs(args, order, a.jobs, out / "jobs", meta["backend"])
        print(f"jobs: {len(tasks)} tasks in {summary['wall_s'] / 60:.1f} min with {a.jobs} at once; "
              f"{maze_jobs.record(results, summary, meta)}", file=sys.stderr)
        failed = [t for t, r in summary["tasks"].items() if r["rc"] != 0]
        if failed:
            raise SystemExit(f"--jobs: {', '.join(failed)} failed; their logs are in {out / 'jobs'} (re-run to resume)")
        return maze_jobs.tables(results)
    table1, table2, sweep_log, curves = {}, {}, {}, {}  # this call's rows
    for task in tasks:
        tr = TaskRun(preset, task, out, base_seed=0, devices=a.devices, critics=a.critics, policies=a.policies,
                     skills_dir=skills_dir, repr_dir=repr_dir, rep=rep).train()
        best = tr.best_config()
        table1[task] = {f"eps_{eps}": tr.evaluate(task, best, eps) for eps in (0.05, 0.0)}
        table1[task]["config"] = tr.p.sweep[best]
        table1[task]["chunks"] = tr.p.chunks
        table1[task]["chunks_trained"] = len(tr.history)  # fewer where the preset's stop rule ended it early
        table1[task]["stop"] = dataclasses.asdict(tr.p.stop) if tr.p.stop else None
        table1[task]["train_s"] = tr.train_s
        if tr.timed_chunks < len(tr.history):
            table1[task]["train_s_chunks"] = tr.timed_chunks  # train_s covers only these chunks
        if preset.ddqn.explore_noop:  # the policy as it trained: greedy, but a random skill after a no-op
            table1[task][NOOP_EVAL] = tr.evaluate(task, best, 0.0, after_noop=True)
        table1[task]["run"] = {**{k: meta[k] for k in ("commit", "date", "command", "explore_noop")},
                               "device": runinfo.device_label(meta)}
        sweep_log[task] = {"configs": list(tr.p.sweep), "validation_success": getattr(tr, "sweep_scores", None),
                           "validation_spl": getattr(tr, "sweep_spl", None), "chosen": best}
        curves[task] = tr.history
        print(f"{task}: success {table1[task]['eps_0.05']['success']:.2f} (eps 0.05), "
              f"{table1[task]['eps_0.0']['success']:.2f} (eps 0), SPL {table1[task]['eps_0.05']['spl']:.2f}",
              file=sys.stderr)
        if preset.transfer and task == preset.transfer[0]:  # Table 2 as soon as its source is trained
            for t in preset.transfer[1]:  # the paper's protocol (the target's skills only), and all 13
                table2[t] = {f"eps_{eps}": tr.evaluate(t, best, eps, "target") for eps in (0.05, 0.0)}
                table2[t]["all_skills"] = {f"eps_{eps}": tr.evaluate(t, best, eps) for eps in (0.05, 0.0)}
                if preset.ddqn.explore_noop:
                    table2[t][NOOP_EVAL] = tr.evaluate(t, best, 0.0, "target", after_noop=True)
                lib = tr.trainer.library
                names = [sk.name for sk, ok in zip(lib, available(lib, M.make(t).objects), strict=True) if ok]
                table2[t].update(skills="target", allowed=names, run=table1[task]["run"])
        last = task == tasks[-1]
        with maze_jobs.table_lock(results):  # other calls (`--jobs` children) may write the same tables
            t1, t2, sweeps, all_curves = merged_rows(results, meta, tasks, table1, table2, sweep_log, curves)
            meta["wall_s"] = time.perf_counter() - t_start
            # until the last task, tables go to <results>/partial: an interrupted run never replaces finished tables
            write_outputs(results if last else results / "partial", {**meta, "partial": not last}, preset, t1, t2,
                          sweeps, all_curves)
        del tr
        if not last:  # room for the next task's programs (after the last, the caller may still use the caches)
            release_compiled()
    shutil.rmtree(results / "partial", ignore_errors=True)  # the finished tables replace the partial ones
    return t1, t2


if __name__ == "__main__":
    main()
