"""Offline maze baselines (paper §5.1, App. A.1): an AE or CPC encoder trained on observation transitions
from all maze tasks (the skills executed open loop), for the DDQN (`train_maze --repr ae|cpc`).

    python -m experiments.train_repr --method ae|cpc [--preset smoke|cpu|full] [--out DIR] [--results DIR]

Collects the transitions (`vfs_jax.repr.dataset`, 10^5 in `cpu` / `full` as in the paper; a held-out set
from another seed; cached in `--data`, so AE and CPC train on the same ones), trains with `vfs_jax.repr.fit`
chunk by chunk (orbax checkpoints in `<out>/fit`, re-running resumes), then writes the encoder to
`<out>/encoder` (with its codes' mean and std on the training observations, which
`train_maze --standardize-codes` reads) and metrics (training curve, held-out loss and accuracy, the codes'
stats) to `<results>/metrics.json`.
`smoke` writes under --out only.
"""

import argparse
import dataclasses
import pathlib
import sys
import time

import jax
import numpy as np

from experiments import runinfo
from vfs_jax.repr import baselines as B
from vfs_jax.repr.dataset import collect
from vfs_jax.repr.encoders import VIEWS
from vfs_jax.repr.fit import OfflineConfig, OfflineFit
from vfs_jax.run import Run, run_chunks, write_json
from vfs_jax.skills.starts import TASKS, StartSampler
from vfs_jax.vfs import SkillObs

ROOT = pathlib.Path(__file__).resolve().parents[1]


@dataclasses.dataclass(frozen=True)
class Preset:
    name: str
    tasks: tuple[str, ...]
    walkers: int  # per task
    transitions: int
    held_out: int
    fit: OfflineConfig
    chunks: int
    dim: int = 13  # the paper's embedding size for the maze (1x; the ablation uses 2x, 5x)


PRESETS = {
    "smoke": Preset("smoke", ("KeyCorridorGoal-S3R3",), 16, 512, 128,
                    OfflineConfig(batch=32, updates_per_chunk=20), 2),
    # 16 x 250 updates of 128 (~5 passes over the data): AE ~15 min, CPC ~10 min on the 2-core CPU (session 14)
    "cpu": Preset("cpu", TASKS, 64, 100_000, 4096, OfflineConfig(batch=128, updates_per_chunk=250), 16),
    "full": Preset("full", TASKS, 256, 100_000, 4096, OfflineConfig(batch=256, updates_per_chunk=500), 40),
}


def default_out(method: str, preset: str, dim: int = 13) -> pathlib.Path:
    return pathlib.Path("runs/repr") / (method if dim == 13 else f"{method}_{dim}") / preset


def transitions(p: Preset, seed: int, cache: pathlib.Path | None) -> tuple[dict, dict]:
    """(training, held-out) transitions of the preset: loaded from `cache` (.npz) when it exists, else
    collected (`vfs_jax.repr.dataset.collect`) and written there, so AE and CPC share one collection."""
    if cache is not None and cache.exists():
        with np.load(cache) as f:
            d = {k: f[k] for k in f.files}
        obs = lambda s: SkillObs(image=d[f"{s}_image"], carrying=d[f"{s}_carrying"])
        return {"obs": obs("obs"), "next": obs("next")}, {"obs": obs("held_obs"), "next": obs("held_next")}
    sampler = StartSampler(p.tasks, p.walkers, p.walkers * len(p.tasks))
    data = collect(sampler, jax.random.fold_in(jax.random.PRNGKey(seed), 0), p.transitions)
    held = collect(sampler, jax.random.fold_in(jax.random.PRNGKey(10_000), seed), p.held_out)
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        arrays = {f"{pre}{s}_{f}": getattr(d[s], f) for pre, d in (("", data), ("held_", held))
                  for s in ("obs", "next") for f in ("image", "carrying")}
        tmp = cache.with_suffix(".tmp.npz")
        np.savez(tmp, **arrays)
        tmp.replace(cache)  # never a half-written cache
    return data, held


def spread(embed, params, held: dict, n: int = 1024) -> dict:
    """What the embedding separates: the mean distance between an observation's and the next one's embedding
    (one skill apart, same layout) against the mean distance between two random held-out observations
    (mostly other layouts), and their ratio. A ratio near 0: the embedding encodes the layout, hardly the
    agent's progress in it, which is what the high level must see."""
    f = jax.jit(lambda o: embed(params, o))
    m = min(n, len(held["obs"].image))
    take = lambda o: jax.tree.map(lambda x: x[:m], o)
    za, zb = np.asarray(f(take(held["obs"]))), np.asarray(f(take(held["next"])))
    step = float(np.linalg.norm(za - zb, axis=-1).mean())
    pair = float(np.linalg.norm(za - np.roll(za, 1, axis=0), axis=-1).mean())
    return {"step_distance": step, "pair_distance": pair, "step_to_pair": step / max(pair, 1e-12)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--method", choices=B.METHODS, required=True)
    ap.add_argument("--preset", choices=tuple(PRESETS), default=None, help="smoke (CI), cpu (CPU default), full")
    ap.add_argument("--dim", type=int, default=None, help="embedding size (default 13, the paper's 1x)")
    ap.add_argument("--out", default=None, help="folder of the encoder (default runs/repr/<method>/<preset>)")
    ap.add_argument("--results", default=None, help="where metrics go (default results/repr/<method>; smoke: <out>)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=None,
                    help="transitions cache (.npz; default runs/repr/transitions_<preset>_seed<seed>.npz, shared by "
                         "the methods; collected when missing; smoke: none)")
    ap.add_argument("--cpc-negatives", choices=B.CPC_NEGATIVES, default=None,
                    help="CPC's negatives: the batch's other next observations (batch, the default) or those and the "
                         "anchor's own observation (batch+present: a code must move with the skill's effect)")
    ap.add_argument("--view", choices=VIEWS, default=None,
                    help="what CPC's encoder reads: the padded grid (grid, the default) or the grid re-centred on "
                         "the agent and turned to its heading (egocentric)")
    a = ap.parse_args(argv)
    if a.cpc_negatives and a.method != "cpc":
        raise SystemExit(f"--cpc-negatives applies to --method cpc, got --method {a.method}")
    if a.view and a.method != "cpc":
        raise SystemExit(f"--view applies to --method cpc, got --method {a.method}")
    p = PRESETS[a.preset or ("cpu" if jax.default_backend() == "cpu" else "full")]
    if a.dim is not None:
        if a.dim < 1:
            raise SystemExit(f"--dim must be >= 1, got {a.dim}")
        p = dataclasses.replace(p, dim=a.dim)
    neg = ("_present" if a.cpc_negatives == "batch+present" else "") + ("_ego" if a.view == "egocentric" else "")
    # (the options' encoders and metrics apart from the default's)
    out = pathlib.Path(a.out) if a.out else default_out(a.method + neg, p.name, p.dim)
    suffix = neg + ("" if p.dim == 13 else f"_{p.dim}")
    results = pathlib.Path(a.results) if a.results else (
        out / "results" if p.name == "smoke" else ROOT / "results" / "repr" / f"{a.method}{suffix}")
    command = " ".join(["python -m experiments.train_repr", *(argv if argv is not None else sys.argv[1:])])
    obj = B.make(a.method, p.dim, negatives=a.cpc_negatives, view=a.view)
    meta = {**runinfo.meta("flax", "optax", "orbax-checkpoint"), "preset": p.name, "reduced": p.name != "full",
            "command": command, "method": a.method, "dim": p.dim, **B.objective_options(obj)}
    print(f"train_repr {a.method} preset={p.name}{' (REDUCED)' if p.name != 'full' else ''} on {meta['backend']}",
          file=sys.stderr)
    t0 = time.perf_counter()
    key = jax.random.PRNGKey(a.seed)
    cache = pathlib.Path(a.data) if a.data else (
        None if p.name == "smoke" else pathlib.Path("runs/repr") / f"transitions_{p.name}_seed{a.seed}.npz")
    data, held = transitions(p, a.seed, cache)
    t_data = time.perf_counter() - t0
    print(f"{len(data['obs'].image)} transitions ({t_data:.0f} s)", file=sys.stderr)
    fit = OfflineFit(p.fit, obj)
    run = Run(out / "fit", {"preset": p.name, "method": a.method, "dim": p.dim, "tasks": p.tasks,
                            "transitions": p.transitions, "fit": dataclasses.asdict(p.fit), "chunks": p.chunks,
                            "seed": a.seed, **B.objective_options(obj)},
              defaults=B.objective_options(B.make(a.method)))  # fits before the options had the defaults
    data_dev = jax.device_put(data)
    chunk = jax.jit(fit.chunk)
    rec = lambda m: {k: float(v) for k, v in m.items() if k not in ("nan_step", "updates")}
    fs, hist = run_chunks(run, lambda: fit.init(jax.random.fold_in(key, 1)), lambda s: chunk(s, data_dev),
                          p.chunks, f"{a.method} ({p.name})", rec)
    run.close()
    loss = jax.jit(lambda params, b: obj.loss(params, b, jax.random.PRNGKey(0)))
    n = len(held["obs"].image)
    bs = min(p.fit.batch, n)
    parts = [jax.device_get(loss(fs.params, jax.tree.map(lambda x: x[i:i + bs], held)))
             for i in range(0, n - bs + 1, bs)]
    held_out = {"loss": float(np.mean([x[0] for x in parts])),
                **{k: float(np.mean([x[1][k] for x in parts])) for k in parts[0][1]}, "n": n}
    held_out.update(spread(obj.embed, fs.params["encoder"], held))
    stats = B.code_stats(obj.embed, fs.params["encoder"], data["obs"])  # for train_maze --standardize-codes
    B.save_encoder(out, a.method, obj.embed, fs.params["encoder"], stats, B.objective_options(obj))
    meta.update(wall_s=time.perf_counter() - t0, data_s=t_data, fit_s=sum(h["seconds"] for h in hist),
                transitions=len(data["obs"].image), memory_mb=sum(x.nbytes for x in jax.tree.leaves(data)) / 2 ** 20)
    codes = {"mean": stats[0].tolist(), "std": stats[1].tolist()}  # per dimension, on the training observations
    write_json(results / "metrics.json", {**meta, "held_out": held_out, "codes": codes, "curve": hist})
    print(f"held out: {held_out}; wrote {out}/encoder and {results}/metrics.json", file=sys.stderr)
    return held_out


if __name__ == "__main__":
    main()
