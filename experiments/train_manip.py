"""`make train-manip`: VFS-MB end to end on the table top (paper §6, App. A.2, Table 3).

    python -m experiments.train_manip [--preset smoke|cpu|full] [--tasks Tabletop-O5,Tabletop-O10]
        [--methods VFS,Oracle State,Raw Image,VAE,CPC] [--planners random,cem,mppi] [--data DIR] [--out DIR]
        [--results DIR] [--candidates K] [--rounds N] [--model-chunks N] [--unroll K] [--score mse|held]

Per task: collects the skill-transition shards (or reuses them, `collect_manip`), trains the image critics
(or reuses them, `train_manip_critics`) and the VAE / CPC image encoders (100-d, issue 17), trains one
one-step model per method on the training shards
(`vfs_jax.mb.model`, orbax checkpoints: rerun to resume), then evaluates MPC (`vfs_jax.mb.mpc`) on start
scenes with semantic goals whose goal scenes the scripted solver reached (`envs.manip.solver`). Writes
`<results>/table3.json` and `.md` (ours beside the paper's), a value-trace PNG and a t-SNE PNG of Z.
A planner budget (K, CEM / MPPI rounds), model fit or score (`--score held`: only the relations the goal's Z
reads as held, `manip_methods.held_distance`) other than the preset's gives rows labelled apart.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # the episode GIF renders offscreen; read when mujoco is imported

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import functools
import hashlib
import json
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

import envs.manip as manip
from envs.manip import goals, solver
from envs.manip.cskill import CSkillStep
from experiments import manip_figures, manip_methods, runinfo
from experiments import train_manip_critics as TC
from vfs_jax import shard
from vfs_jax.data import shards as S
from vfs_jax.mb import mpc
from vfs_jax.mb.model import ModelConfig, ModelFit, Transitions, windows
from vfs_jax.mb.planners import COSTS, PlannerConfig, make_plan
from vfs_jax.repr.fit import OfflineConfig, OfflineFit
from vfs_jax.repr.image_baselines import ImageBaseline
from vfs_jax.rl.evaluate import wilson
from vfs_jax.run import Run, run_chunks, write_json

HORIZON = {"Tabletop-O5": 7, "Tabletop-O10": 15}  # the paper's H
EVAL_SEED = 5  # the MPC's key: every evaluation (and a probe rerunning one) draws the same


@dataclasses.dataclass(frozen=True)
class Preset:
    name: str
    model: ModelConfig
    chunks: int
    episodes: int
    hidden: tuple[int, ...] = (500, 500, 500)
    candidates: int = 50
    horizon: dict | None = None  # None: the paper's H per task
    iterations: int = 4  # CEM / MPPI rounds
    model_chunks: int | None = None  # the one-step models' chunks (None: `chunks`, which the encoders train for)
    image_channels: tuple[int, ...] = (32, 64)
    image_hidden: int = 512
    image_size: int = 16  # the pooled image of Raw Image and of the VAE / CPC encoders
    score: str = "mse"  # the planner's score (`manip_methods.SCORES`): the method's own (paper), or "held"

    def task_horizon(self, task: str) -> int:
        """The planner's H on `task` (the paper's unless the preset names its own)."""
        return (self.horizon or HORIZON)[task]

    @property
    def fit_chunks(self) -> int:
        """The one-step models' training chunks."""
        return self.model_chunks or self.chunks

    def planner(self, kind: str, horizon: int, cost: str) -> PlannerConfig:
        """The planner `kind` at this preset's budget (random shooting: one round of K)."""
        return PlannerConfig(kind=kind, candidates=self.candidates, horizon=horizon, cost=cost,
                             iterations=1 if kind == "random" else self.iterations)


PRESETS = {
    "smoke": Preset("smoke", ModelConfig(batch=16, updates_per_chunk=10), 2, 3, hidden=(32, 32), candidates=8,
                    horizon={"Tabletop-O5": 2, "Tabletop-O10": 2}, iterations=2, image_channels=(8,), image_hidden=32),
    "cpu": Preset("cpu", ModelConfig(batch=256, updates_per_chunk=250), 12, 100),
    "full": Preset("full", ModelConfig(batch=1024, updates_per_chunk=500), 40, 100),
}


def trajectories(method, folder, shards) -> tuple[np.ndarray, np.ndarray]:
    """The method's x [b, L + 1, ...] and the skills o [b, L] of the chained trajectories of `shards`."""
    xs, os_ = [], []
    for i in shards:
        sh = S.read_shard(S.shard_path(folder, i))
        b, l1 = sh["rgb"].shape[:2]
        flat = lambda k: sh[k].reshape(b * l1, *sh[k].shape[2:])
        x = manip_methods.features_in_batches(method, flat("rgb"), flat("depth"), flat("state"))
        xs.append(x.reshape(b, l1, *x.shape[1:]))
        os_.append(sh["skill"].reshape(b, l1 - 1).astype(np.int32))
    return np.concatenate(xs), np.concatenate(os_)


def pairs(x, o) -> Transitions:
    """The (x, o, x') of every step of trajectories x [b, L + 1, ...], o [b, L]."""
    flat = lambda v: jnp.asarray(v.reshape(-1, *x.shape[2:]))
    return Transitions(flat(x[:, :-1]), jnp.asarray(o.reshape(-1)), flat(x[:, 1:]))


def transitions(method, folder, shards) -> Transitions:
    """The method's (x, o, x') over the chained trajectories of `shards`."""
    return pairs(*trajectories(method, folder, shards))


def critics_binding(fitted) -> dict:
    """What binds a model over Z to the critics it read (`train_manip_critics.fit`'s result): their config and
    last history entry, hashed into the model's folder name."""
    return {"config": fitted[5], "last": fitted[2][-1] if fitted[2] else None}


def train_model(p: Preset, method, task: str, data, out: pathlib.Path, n_train: int, n: int, critics_run=None):
    """Train (or resume, or reload) the method's one-step model; `critics_run` (the VFS critics' or the VAE /
    CPC encoder's config and last history entry) binds the model to the representation it learned. With
    `ModelConfig.unroll` k > 1 the model fits its own k-step rollouts (`model.Windows`). Held out: the one-step
    error and the error of the rollout over the task's planning horizon, step by step."""
    fit = ModelFit(p.model, method.model)
    k = p.model.unroll
    train_traj = trajectories(method, data, range(n_train))
    train = pairs(*train_traj) if k == 1 else windows(*train_traj, k)
    n_transitions = int(np.prod(train_traj[1].shape))
    del train_traj
    test_traj = trajectories(method, data, range(n_train, n))
    test = pairs(*test_traj)
    chunks = p.fit_chunks
    model_cfg = dataclasses.asdict(p.model)
    if model_cfg["unroll"] == 1:  # the folders written before the option keep resuming
        del model_cfg["unroll"]
    config = {"preset": p.name, "task": task, "method": method.name, "model": model_cfg,
              "net": repr(method.model), "chunks": chunks, "data": str(data), "train_shards": n_train,
              "critics": critics_run if method.name in manip_methods.READS_CRITICS else None}
    if method.name in manip_methods.ENCODED:
        config["encoder"] = critics_run
    folder = method.name.replace(" ", "_")
    bind = config["critics"] if config["critics"] is not None else config.get("encoder")
    if bind is not None:  # new critics / encoder, new folder: the model is never resumed over another x
        tag = json.dumps(bind, sort_keys=True, default=str).encode()
        folder += "-" + hashlib.sha1(tag).hexdigest()[:8]
    if chunks != p.chunks:  # a longer (or shorter) fit is a run of its own beside the encoders' length
        folder += f"-c{chunks}"
    if k != 1:
        folder += f"-u{k}"
    run = Run(out / "models" / folder, config)
    init = jax.jit(fit.init)
    chunk = functools.partial(jax.jit(fit.chunk), data=train)
    st, hist = run_chunks(run, lambda: init(jax.random.PRNGKey(1)), chunk, chunks, f"model {method.name} ({p.name})",
                          lambda m: {"loss": float(m["loss"])})
    run.close()
    h = min(p.task_horizon(task), test_traj[1].shape[1])
    held = {**fit.evaluate(st.params, test), **fit.evaluate_rollout(st.params, windows(*test_traj, h))}
    return st.params, {"history": hist, "held_out": held, "train_transitions": n_transitions,
                       "unroll": k}


@functools.lru_cache(maxsize=1)
def _pooled_pairs(data: str, n_train: int, size: int) -> Transitions:
    """Consecutive pooled images of the training shards, read once for both encoders (VAE, CPC)."""
    return transitions(manip_methods.make("Raw Image", image_size=size), pathlib.Path(data), range(n_train))


def train_encoder(p: Preset, name: str, task: str, data, out: pathlib.Path, n_train: int):
    """The VAE / CPC image encoder (`vfs_jax.repr.image_baselines`, 100-d), trained offline on consecutive
    pooled images of the training shards (orbax checkpoints: rerun to resume). ((objective, encoder params),
    info: history and the run's config, which binds the model trained over this encoder)."""
    obj = ImageBaseline(manip_methods.ENCODED[name], size=p.image_size, channels=p.image_channels)
    pairs = _pooled_pairs(str(data), n_train, obj.size)
    cfg = OfflineConfig(batch=p.model.batch, updates_per_chunk=p.model.updates_per_chunk)
    fit = OfflineFit(cfg, obj)
    config = {"preset": p.name, "task": task, "method": name, "objective": repr(obj), "fit": dataclasses.asdict(cfg),
              "chunks": p.chunks, "data": str(data), "train_shards": n_train}
    run = Run(out / "encoders" / name, config)
    chunk = functools.partial(jax.jit(fit.chunk), data={"obs": pairs.x, "next": pairs.x_next})
    st, hist = run_chunks(run, lambda: jax.jit(fit.init)(jax.random.PRNGKey(3)), chunk, p.chunks,
                          f"encoder {name} ({p.name})", lambda m: {k: float(v) for k, v in m.items()
                                                                    if k not in ("nan_step", "updates")})
    run.close()
    return (obj, st.params["encoder"]), {"history": hist, "config": config}


def eval_tasks(env, step, n: int, seed: int = 2026):
    """Start scenes and goals whose goal scene the solver reached (goals already met at the start are
    skipped): (starts, must, goal states, kinds, per-kind solver reach counts)."""
    sample, met = batched(env.sample_task), batched(env.goal_reached)
    keep, tried = [], {k: [0, 0] for k in goals.GOAL_KINDS}
    for r in range(8):
        starts, kind, must = sample(jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed), r), n))
        end, reached, _ = solver.solve(env, step, starts, np.asarray(must))
        fresh = ~np.asarray(met(starts, must))
        for k, ok, f in zip(np.asarray(kind), reached, fresh, strict=True):
            if f:
                tried[goals.GOAL_KINDS[k]][0] += 1
                tried[goals.GOAL_KINDS[k]][1] += int(ok)
        idx = np.flatnonzero(reached & fresh)
        keep.append(tuple(jax.tree.map(lambda x: np.asarray(x)[idx], t) for t in (starts, kind, must, end)))
        if sum(len(k[1]) for k in keep) >= n:
            break
    starts = jax.tree.map(lambda *a: np.concatenate(a)[:n], *[k[0] for k in keep])
    kinds = np.concatenate([k[1] for k in keep])[:n]
    must = np.concatenate([k[2] for k in keep])[:n]
    ends = jax.tree.map(lambda *a: np.concatenate(a)[:n], *[k[3] for k in keep])
    return starts, must, ends, kinds, {k: {"tried": v[0], "reached": v[1]} for k, v in tried.items()}


@functools.lru_cache(maxsize=None)
def batched(fn):
    """jit(vmap(fn)), one per function (bound methods of one env compare equal), so nothing recompiles."""
    return jax.jit(jax.vmap(fn))


@functools.lru_cache(maxsize=None)
def make_observe(env, method):
    """observe(states) -> (x, valid): camera, state vector and the method's features in one compiled call."""

    def observe(states):
        rgb, depth = jax.vmap(env.render)(states)
        mm = jnp.clip(jnp.round(depth * 1000.0), 0, 65535).astype(jnp.uint16)
        v = jax.vmap(lambda s: env.observe(s).vector())(states)
        x = method.features(rgb, mm, v)
        return x, method.valid(x, v)

    return jax.jit(observe)


def evaluate(env, step, method, params, planner: PlannerConfig, starts, must, goal_x, key, budget, backend="c",
             devices: int | None = None, on_step=None):
    """MPC over all episodes at once: the host loop over C MuJoCo skills, or (backend "mjx") the whole
    episode as one jitted `lax.scan` of plan, MJX skill, camera and critics (the accelerator path), its
    episodes split over `devices` local devices (default all) where they divide evenly. `on_step(t, states,
    info)` (host loop only) sees each step's states and skill info."""
    if on_step is not None and backend == "mjx":
        raise ValueError("evaluate: on_step needs the host loop (backend 'c'); the mjx episode is one compiled scan")
    plan = jax.vmap(make_plan(planner, method.model, method.score), in_axes=(None, 0, 0, 0, 0))
    met = batched(env.goal_reached)
    must_j = jnp.asarray(must)
    if backend == "mjx":
        n_dev = len(jax.local_devices()) if devices is None else devices
        split = shard.env_devices(n_dev, len(goal_x))
        mesh = shard.mesh(n_dev, envs=split) if split > 1 else None
        episodes = jax.jit(mpc.make_scan(plan, make_observe(env, method), step, lambda s: met(s, must_j), budget,
                                         mesh))
        goal = jnp.asarray(goal_x)
        if mesh is not None:
            starts, goal = shard.put_envs(starts, mesh), shard.put_envs(goal, mesh)
        return episodes(params, starts, goal, key)[1]
    plan = jax.jit(plan)
    bar = tqdm(total=budget, desc=f"MPC {method.name} {planner.kind}", file=sys.stderr, leave=False)
    eps = mpc.run(plan, params, make_observe(env, method), step, lambda s: met(s, must_j), starts, jnp.asarray(goal_x),
                  key, budget, progress=lambda t, done: bar.update(1) or bar.set_postfix(solved=f"{done.mean():.2f}"),
                  on_step=on_step)
    bar.close()
    return eps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", choices=tuple(PRESETS), default=None, help="smoke (CI), cpu (CPU default), full")
    ap.add_argument("--tasks", default="Tabletop-O5,Tabletop-O10")
    ap.add_argument("--methods", default=",".join(manip_methods.METHODS))
    ap.add_argument("--planners", default="random,cem,mppi")
    ap.add_argument("--cost", default="final", help="planner costs, comma-separated: final (paper), min, sum")
    ap.add_argument("--candidates", type=int, default=None,
                    help="K candidate sequences per round (default: the preset's, the paper's 50)")
    ap.add_argument("--model-chunks", type=int, default=None,
                    help="the one-step models' training chunks (default: the preset's)")
    ap.add_argument("--unroll", type=int, default=None,
                    help="fit the models on their own k-skill rollouts (default 1: the paper's one-step loss)")
    ap.add_argument("--score", choices=manip_methods.SCORES, default=None,
                    help="mse: each method's own distance to the goal (paper); held: for the methods over skill "
                         "values, only the dims where the goal's Z reads a held relation")
    ap.add_argument("--rounds", type=int, default=None,
                    help="CEM / MPPI rounds of K candidates (default: the preset's; random shooting always 1)")
    ap.add_argument("--backend", choices=("c", "mjx"), default=None,
                    help="skills on c (C MuJoCo, CPU default) or mjx (one jitted episode, accelerator default)")
    ap.add_argument("--devices", type=int, default=None,
                    help="local devices the mjx backend splits the evaluation episodes over (default: all)")
    ap.add_argument("--data", default=None,
                    help="one task's shard folder, used as it is (default data/manip/<task>/<preset>, collected or "
                         "completed first)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--results", default=None)
    ap.add_argument("--merge-from", default=None, metavar="DIR",
                    help="only merge the Table 3 rows of DIR/table3.json (another call's --results, same preset) "
                         "into --results, keeping each row's own command; nothing is trained or evaluated")
    a = ap.parse_args(argv)
    if a.merge_from:
        if not a.results:
            ap.error("--merge-from needs --results (the folder to merge into)")
        src = json.loads((pathlib.Path(a.merge_from) / "table3.json").read_text())
        dst = pathlib.Path(a.results) / "table3.json"
        if dst.exists() and json.loads(dst.read_text()).get("preset") != src.get("preset"):
            ap.error(f"--merge-from: {dst} holds another preset's table than {a.merge_from} ({src.get('preset')})")
        return write_table3(pathlib.Path(a.results), src)
    p = PRESETS[a.preset or ("cpu" if jax.default_backend() == "cpu" else "full")]
    backend = a.backend or ("c" if jax.default_backend() == "cpu" else "mjx")
    tasks, methods, planners, costs = (x.split(",") for x in (a.tasks, a.methods, a.planners, a.cost))
    for c in costs:
        if c not in COSTS:
            ap.error(f"--cost: unknown cost {c!r}; allowed: {', '.join(COSTS)}")
    for t in tasks:
        if t not in manip.NAMES:
            ap.error(f"--tasks: unknown task {t!r}; allowed: {', '.join(manip.NAMES)}")
    for m in methods:
        if m not in manip_methods.ALL:
            ap.error(f"--methods: unknown method {m!r}; allowed: {', '.join(manip_methods.ALL)}")
    for flag, v in (("--candidates", a.candidates), ("--rounds", a.rounds), ("--model-chunks", a.model_chunks),
                    ("--unroll", a.unroll)):
        if v is not None and v < 1:
            ap.error(f"{flag} must be a positive int, got {v}")
    p = dataclasses.replace(p, candidates=a.candidates or p.candidates, iterations=a.rounds or p.iterations,
                            model_chunks=a.model_chunks or p.model_chunks, score=a.score or p.score,
                            model=dataclasses.replace(p.model, unroll=a.unroll or p.model.unroll))
    for k in planners:
        try:
            PlannerConfig(kind=k, candidates=p.candidates)
        except ValueError as e:
            ap.error(f"--planners: {e}")
    if p.score != "mse" and set(methods) - set(manip_methods.VALUE_METHODS):
        ap.error(f"--score {p.score} reads skill values: it applies to --methods "
                 f"{','.join(manip_methods.VALUE_METHODS)} only, got {a.methods!r}")
    if a.data is not None and len(tasks) != 1:
        ap.error(f"--data names one task's shards; pass one --tasks, got {a.tasks!r}")
    default = f"runs/manip/{p.name}/results" if p.name == "smoke" else f"results/manip/{p.name}"
    results = pathlib.Path(a.results or default)
    t0 = time.perf_counter()
    rows, extra = [], {}
    for task in tasks:
        out = pathlib.Path(a.out or f"runs/manip/{p.name}") / task
        cp = TC.PRESETS[p.name]
        data = TC.ensure_data(task, p.name, a.data or (out / "data" if p.name == "smoke" else None))
        fitted, crit = (None, None, [], None, None, None), {"held_out": None, "bars_met": None}
        if set(methods) & set(manip_methods.READS_CRITICS):  # only VFS (and VFS gated) read the critics
            fitted = TC.fit(cp, task, "image", data, out / "critics" / "image")
            crit = TC.report(cp, task, "image", data, fitted, results / f"critics_{task}", "python -m experiments."
                             f"train_manip_critics --preset {p.name} --task {task} (inside train_manip)", t0)
        critics, cparams = fitted[:2]
        env = manip.make(task)
        step = CSkillStep(env) if backend == "c" else batched(env.step)
        n = S.complete_shards(data)
        n_train = n - max(1, n // 10)
        horizon = p.task_horizon(task)
        starts, must, ends, kinds, reach = eval_tasks(env, step, p.episodes)
        info = {"solver_reach": reach, "episodes": int(len(kinds)), "horizon": horizon, "budget": 2 * horizon,
                "critics_held_out": crit["held_out"], "critics_bars_met": crit["bars_met"], "models": {}}
        for name in methods:
            encoder, bound = None, critics_binding(fitted)
            if name in manip_methods.ENCODED:
                encoder, einfo = train_encoder(p, name, task, data, out, n_train)
                info.setdefault("encoders", {})[name] = einfo["history"]
                bound = {"config": einfo["config"], "last": einfo["history"][-1]}
            method = manip_methods.make(name, critics, cparams, p.hidden, p.image_size, p.image_channels,
                                        p.image_hidden, encoder)
            params, minfo = train_model(p, method, task, data, out, n_train, n, bound)
            method = manip_methods.scored(method, p.score)  # the same model; the planner's score may differ
            info["models"][name] = minfo
            goal_x, _ = make_observe(env, method)(jax.tree.map(jnp.asarray, ends))
            best = None
            for cost in costs:
                for k in planners:
                    cfg = p.planner(k, horizon, cost)
                    eps = evaluate(env, step, method, params, cfg, jax.tree.map(jnp.asarray, starts), must, goal_x,
                                   jax.random.PRNGKey(EVAL_SEED), 2 * horizon, backend, a.devices)
                    ok = np.asarray(eps.success)
                    rows.append({"task": task, "method": name, "planner": k, "cost": cost,
                                 "candidates": cfg.candidates, "rounds": cfg.iterations,
                                 "model_chunks": p.fit_chunks, "unroll": p.model.unroll, "score": p.score,
                                 "budget_label": budget_label(cfg, p, PRESETS[p.name]), "success": float(ok.mean()),
                                 "n": int(ok.size), "ci95": list(wilson(int(ok.sum()), ok.size)),
                                 "success_first20": float(ok[:20].mean()),
                                 "skills_mean": float(np.asarray(eps.skills_used)[ok].mean()) if ok.any() else None,
                                 "by_goal_kind": {g: float(ok[kinds == i].mean()) if (kinds == i).any() else None
                                                  for i, g in enumerate(goals.GOAL_KINDS)}})
                    print(rows[-1], file=sys.stderr)
                    if name == "VFS" and (best is None or ok.mean() > best[0]):
                        best = (ok.mean(), eps, f"{k}, cost {cost}")
            if best is not None:  # the figures of VFS's best planner
                solved = np.flatnonzero(np.asarray(best[1].success) & (np.asarray(best[1].skills_used) > 0))
                manip_figures.value_trace(results / f"value_trace_{task}.png", best[1], int(solved[0]) if solved.size
                                          else 0, f"{task} ({best[2]})")
                info["gif"] = manip_figures.episode_gif(results / f"episode_{task}.gif", env, starts, best[1], task)
            if name == "VFS":
                manip_figures.tsne(results / f"tsne_{task}.png", method, data, n - 1, task)
        extra[task] = info
    payload = {**runinfo.meta("flax", "optax", "orbax-checkpoint", "mujoco"), "preset": p.name,
               "skills_backend": backend,
               "reduced": p.name != "full", "command": " ".join(["python -m experiments.train_manip",
                                                                 *(sys.argv[1:] if argv is None else argv)]),
               "wall_s": time.perf_counter() - t0, "rows": rows, "tasks": extra,
               "paper": runinfo.paper_table("table3_manipulation_success")}
    return write_table3(results, payload)


def budget_label(cfg: PlannerConfig, p: Preset, preset: Preset) -> str:
    """'' for the preset's planner budget and model fit, else ' K=200 x 8 rounds' (' K=200' for random
    shooting) and / or ' model 60 chunks' / ' unroll 4' / ' score held': set apart in Table 3, so such a row never
    replaces the preset's."""
    rounds = 1 if cfg.kind == "random" else preset.iterations
    label = ""
    if (cfg.candidates, cfg.iterations) != (preset.candidates, rounds):
        label += f" K={cfg.candidates}" + (f" x {cfg.iterations} rounds" if cfg.kind != "random" else "")
    if p.fit_chunks != preset.fit_chunks:
        label += f" model {p.fit_chunks} chunks"
    if p.model.unroll != preset.model.unroll:
        label += f" unroll {p.model.unroll}"
    if p.score != preset.score:
        label += f" score {p.score}"
    return label


def _tagged(table: dict) -> list:
    """The table's rows, each naming the call that measured it (rows written before rows did: the table's)."""
    return [{"run": {k: table[k] for k in ("command", "commit", "date")}, **r} for r in table["rows"]]


def write_table3(results: pathlib.Path, payload: dict) -> dict:
    """Write `results/table3.{json,md}`, keeping the rows of the table already there (same preset) that
    `payload` does not redo (any task, method, planner, cost); every row names the call that measured it.
    The merged payload."""
    payload = {**payload, "rows": _tagged(payload)}
    old = results / "table3.json"
    if old.exists():
        prev = json.loads(old.read_text())
        if prev.get("preset") == payload["preset"]:
            key = lambda r: (r["task"], r["method"], r["planner"], r.get("cost", "final"), r.get("budget_label", ""))
            ran = {key(r) for r in payload["rows"]}
            keep = [r for r in _tagged(prev) if key(r) not in ran]
            payload = {**payload, "rows": keep + payload["rows"],
                       "tasks": {**prev["tasks"], **{t: {**prev["tasks"].get(t, {}), **v}
                                                     for t, v in payload["tasks"].items()}},
                       "earlier_runs": [{k: prev[k] for k in ("command", "commit", "date", "wall_s")}] if keep else []}
    results.mkdir(parents=True, exist_ok=True)
    write_json(old, payload)
    (results / "table3.md").write_text(manip_figures.table3_md(payload))
    print(f"-> {results}/table3.json, table3.md", file=sys.stderr)
    return payload


if __name__ == "__main__":
    main()
