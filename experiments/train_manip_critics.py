"""Table-top critics: V_o for all 90 MoveANearB skills from the camera, by policy evaluation on skill data.

    python -m experiments.train_manip_critics [--preset smoke|cpu|full] [--task Tabletop-O5]
        [--input image|state] [--data DIR] [--out DIR] [--results DIR]

Reads the shards of `experiments.collect_manip` (collects them first when the folder is empty), holds the
last tenth of the shards out (scenes never trained on), trains `ImageCritics` (or the `StateCritics`
ablation) with `vfs_jax.rl.value_regression`, and writes `<out>/` (orbax checkpoints, config, history;
rerun to resume) and `<results>/metrics.json` + `calibration.png`. Bars (issue 14), on held-out scenes:
mean |V_hat - V| <= 0.03 for absent pairs, held relations and skills still to move (executed ones), and
F1 >= 0.98 for "the relation holds" read as V_hat >= a threshold fitted on training data.
"""

import argparse
import dataclasses
import functools
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import envs.manip as manip
from envs.manip import goals, render
from envs.manip import skills as mskills
from experiments import runinfo
from vfs_jax.data import shards as S
from vfs_jax.repr.critics import best_split
from vfs_jax.repr.image_critics import CameraObs, ImageCritics, StateCritics
from vfs_jax.rl.value_regression import Dataset, FitConfig, ValueFit, in_batches, predict, targets
from vfs_jax.run import Run, run_chunks, write_json


@dataclasses.dataclass(frozen=True)
class Preset:
    name: str
    fit: FitConfig
    chunks: int
    channels: tuple[int, ...] = (16, 32, 32)
    hidden: int = 64
    absolute: bool = False  # the pair MLP also reads both keypoints' image positions (`ImageCritics.absolute`)


def _preset(name, chunks, batch, updates, **kw):
    """A preset whose step size decays (cosine) to zero over its `chunks` x `updates` updates: on the cpu
    preset's 91k O5 transitions a constant 1e-3 plateaued with train error = held-out error (underfit)."""
    return Preset(name, FitConfig(batch=batch, updates_per_chunk=updates, aux_weight=0.3, decay_steps=chunks * updates),
                  chunks, **kw)


PRESETS = {
    "smoke": _preset("smoke", 2, 8, 5, channels=(8, 8), hidden=16),
    # cpu: 100 chunks (20,000 updates), the first count to meet all four bars (session 29: 50 left F1 at 0.979)
    "cpu": _preset("cpu", 100, 64, 200, channels=(16, 32, 32), hidden=64),
    "full": _preset("full", 40, 256, 500, channels=(32, 64, 64), hidden=128),
}


def where_targets(task: str, state: np.ndarray) -> np.ndarray:
    """f32[n, 10, 3]: each task object's image (row, column) and presence, from the privileged state
    vectors (`Obs.vector`): the keypoint supervision of `ImageCritics.supervision` (training only)."""
    n = goals.N
    xyz = state[:, : 3 * n].reshape(-1, n, 3)
    return np.concatenate([render.project(manip.make(task).model, xyz), state[:, 3 * n: 4 * n, None]], -1)


def load(folder, input_kind: str, shards=None, task: str = "Tabletop-O5"):
    """(Dataset, arrays for metrics) of the transitions of `shards` (indices) in `folder`."""
    parts = [S.transitions(S.read_shard(S.shard_path(folder, i)), after=False) for i in shards]  # V reads obs only
    t = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    target, weight = targets(t["closed"], t["skill"].astype(np.int64), t["value"])
    image = input_kind == "image"
    obs = CameraObs(jnp.asarray(t["rgb"]), jnp.asarray(t["depth"])) if image else jnp.asarray(t["state"])
    aux = jnp.asarray(where_targets(task, t["state"])) if image else None  # keypoint supervision (aux_weight)
    return Dataset(obs, jnp.asarray(target), jnp.asarray(weight), aux), t


def metrics(v_hat, t, threshold=None) -> dict:
    """The bars' numbers: mean |V_hat - V| per case, and the F1 of 'relation holds' at `threshold`
    (fitted here when None)."""
    closed, skill = t["closed"], t["skill"].astype(np.int64)
    absent, held = closed <= 1e-6, closed >= 1 - 1e-6
    rows = np.arange(len(skill))
    executed = v_hat[rows, skill]
    move = ~held[rows, skill] & ~absent[rows, skill]
    present = ~absent
    y, v = held[present], v_hat[present]
    if threshold is None:
        threshold = best_split(v, y, (1 + mskills.GAMMA ** mskills.CONTROL_STEPS) / 2, 10)
    pred = v >= threshold
    tp, fp, fn = int((pred & y).sum()), int((pred & ~y).sum()), int((~pred & y).sum())
    f1 = 2 * tp / max(2 * tp + fp + fn, 1)
    return {"transitions": int(len(skill)),
            "mae_absent": float(np.abs(v_hat[absent]).mean()) if absent.any() else None,
            "mae_held": float(np.abs(1 - v_hat[held]).mean()) if held.any() else None,
            "mae_to_move": float(np.abs(executed[move] - t["value"][move]).mean()) if move.any() else None,
            "n": {"absent": int(absent.sum()), "held": int(held.sum()), "to_move_executed": int(move.sum())},
            "holds_threshold": float(threshold), "holds_f1": f1, "holds_tp_fp_fn": [tp, fp, fn],
            "move_failures_in_data": float(1 - t["success"][move].mean()) if move.any() else None}


def keypoint_errors(critics, params, data: Dataset, batch: int = 256) -> dict | None:
    """Where the keypoint head's reading goes wrong (diagnostics, not bars): each present object's keypoint
    error in pixels against its projected centre, and objects read absent / present the other way round."""
    if getattr(critics, "head", None) != "keypoints" or data.aux is None:
        return None
    pos, logit = in_batches(jax.jit(functools.partial(critics.keypoints, params)), data.obs, batch)
    where = np.asarray(data.aux)
    on = where[..., 2] > 0.5
    px = np.linalg.norm(pos - where[..., :2], axis=-1)[on] * (critics.image_size - 1) / 2
    return {"objects_present": int(on.sum()), "keypoint_px_mean": float(px.mean()),
            "keypoint_px_p95": float(np.percentile(px, 95)), "keypoint_px_over_2": float((px > 2).mean()),
            "present_read_absent": float((logit[on] < 0).mean()),
            # None where no object is off the table (O10 keeps all ten on it): a mean of nothing is not 0
            "absent_read_present": float((logit[~on] > 0).mean()) if (~on).any() else None}


def calibration_png(path, v_hat, t, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    closed, skill = t["closed"], t["skill"].astype(np.int64)
    rows = np.arange(len(skill))
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.4))
    for a, (name, sel) in zip(ax[:2], (("absent pair (V = 0)", closed <= 1e-6), ("relation held (V = 1)",
                                                                                  closed >= 1 - 1e-6)), strict=True):
        a.hist(v_hat[sel], bins=50, range=(0, 1))
        a.set_title(name)
        a.set_xlabel("V_hat")
    move = (closed[rows, skill] > 1e-6) & (closed[rows, skill] < 1 - 1e-6)
    jitter = np.random.default_rng(0).normal(0, 0.01, move.sum())
    ax[2].scatter(t["value"][move] + jitter, v_hat[rows, skill][move], s=3, alpha=0.3)
    ax[2].plot([0, 1], [0, 1], "k--", lw=0.8)
    ax[2].set_title("executed moves: V_hat vs return")
    ax[2].set_xlabel("return gamma^T 1{success} (jittered)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def ensure_data(task: str, preset: str, data=None) -> pathlib.Path:
    """The shard folder of `task`: the default data/manip/<task>/<preset> is collected or completed first; a
    folder passed as `data` only when it is empty."""
    from experiments import collect_manip

    given = data is not None
    data = pathlib.Path(data or f"data/manip/{task}/{preset}")
    if S.complete_shards(data) < (2 if given else collect_manip.PRESETS[preset]["shards"]):
        print(f"collecting {data} (collect_manip --preset {preset}; it resumes)", file=sys.stderr)
        collect_manip.main(["--preset", preset, "--task", task, "--out", str(data)])
    collected = (S.read_manifest(data) or {}).get("config", {}).get("task")
    if collected != task:
        raise SystemExit(f"{data} holds shards of {collected}, not of --task {task}; pass --data")
    if S.complete_shards(data) < 2:
        raise SystemExit(f"{data} holds {S.complete_shards(data)} shard(s); at least 2 are needed (one held out)")
    return data


def make_critics(p: Preset, input_kind: str):
    if input_kind == "image":
        return ImageCritics(channels=p.channels, hidden=p.hidden, absolute=p.absolute)
    return StateCritics()


def fit(p: Preset, task: str, input_kind: str, data: pathlib.Path, out: pathlib.Path):
    """Train (or resume, or reload when done) the critics on all but the last tenth of the shards:
    (critics, params, history, (train, t_train), (test, t_test), config)."""
    n = S.complete_shards(data)
    n_test = max(1, n // 10)
    critics = make_critics(p, input_kind)
    vfit = ValueFit(p.fit, critics)
    print(f"train_manip_critics preset={p.name}{' (REDUCED)' if p.name != 'full' else ''} {task} input={input_kind}: "
          f"{n - n_test} training shards, {n_test} held out, from {data}", file=sys.stderr)
    train, t_train = load(data, input_kind, range(n - n_test), task)
    test, t_test = load(data, input_kind, range(n - n_test, n), task)
    config = {"preset": p.name, "task": task, "input": input_kind, "fit": dataclasses.asdict(p.fit),
              "chunks": p.chunks, "critics": dataclasses.asdict(critics), "data": str(data), "train_shards": n - n_test}
    run = Run(out, config)
    init = jax.jit(vfit.init)
    chunk = functools.partial(jax.jit(vfit.chunk), data=train)
    state, hist = run_chunks(run, lambda: init(jax.random.PRNGKey(0)), chunk, p.chunks,
                             f"manip critics ({p.name}, {input_kind})",
                             lambda m: {"loss": float(m["loss"]), "mae": float(m["mae"])})
    run.close()
    return critics, state.params, hist, (train, t_train), (test, t_test), config


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", choices=tuple(PRESETS), default=None, help="smoke (CI), cpu (CPU default), full")
    ap.add_argument("--task", default="Tabletop-O5")
    ap.add_argument("--input", choices=("image", "state"), default="image")
    ap.add_argument("--data", default=None, help="shard folder (default data/manip/<task>/<preset>)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--results", default=None)
    ap.add_argument("--absolute", action=argparse.BooleanOptionalAction, default=None,
                    help="the pair MLP also reads both keypoints' image positions (default: the preset's)")
    ap.add_argument("--chunks", type=int, default=None,
                    help="training chunks (default: the preset's); the step size decays to zero over all of them")
    a = ap.parse_args(argv)
    p = PRESETS[a.preset or ("cpu" if jax.default_backend() == "cpu" else "full")]
    if a.absolute is not None:
        p = dataclasses.replace(p, absolute=a.absolute)
    if a.chunks is not None:
        if a.chunks < 1:
            raise SystemExit(f"--chunks must be >= 1, got {a.chunks}")
        p = dataclasses.replace(p, chunks=a.chunks, fit=dataclasses.replace(
            p.fit, decay_steps=a.chunks * p.fit.updates_per_chunk if p.fit.decay_steps else 0))
    t0 = time.perf_counter()
    data = ensure_data(a.task, p.name, a.data)
    sub = a.input
    out = pathlib.Path(a.out or f"runs/manip_critics/{a.task}/{p.name}") / sub
    results = pathlib.Path(a.results or (out / "results" if p.name == "smoke" else f"results/manip/critics_{sub}"))
    fitted = fit(p, a.task, a.input, data, out)
    command = " ".join(["python -m experiments.train_manip_critics", *(sys.argv[1:] if argv is None else argv)])
    return report(p, a.task, a.input, data, fitted, results, command, t0)


def report(p: Preset, task: str, input_kind: str, data, fitted, results: pathlib.Path, command: str, t0: float):
    """The bars on the training and held-out shards: `<results>/metrics.json` and `calibration.png`."""
    critics, params, hist, (train, t_train), (test, t_test), config = fitted
    train_s = sum(h["seconds"] for h in hist)
    m_train = metrics(predict(critics, params, train.obs), t_train)
    v_test = predict(critics, params, test.obs)
    m_test = metrics(v_test, t_test, m_train["holds_threshold"])
    m_test["keypoints"] = keypoint_errors(critics, params, test)
    bars = {"mae_absent": 0.03, "mae_held": 0.03, "mae_to_move": 0.03, "holds_f1": 0.98}
    met = {k: (m_test[k] <= b if k != "holds_f1" else m_test[k] >= b) if m_test[k] is not None else None
           for k, b in bars.items()}
    payload = {**runinfo.meta("flax", "optax", "orbax-checkpoint"), "preset": p.name, "reduced": p.name != "full",
               "command": command, "config": config,
               "wall_s": time.perf_counter() - t0, "train_s": train_s, "train": m_train, "held_out": m_test,
               "bars": bars, "bars_met": met, "history": hist,
               "bytes_per_transition": S.bytes_per_transition(S.read_shard(S.shard_path(data, 0)))}
    results.mkdir(parents=True, exist_ok=True)
    write_json(results / "metrics.json", payload)
    calibration_png(results / "calibration.png", v_test, t_test,
                    f"{task} held-out scenes, {input_kind} critics, preset {p.name}")
    print(f"held out: {m_test}; bars met: {met} -> {results}", file=sys.stderr)
    return payload


if __name__ == "__main__":
    main()
