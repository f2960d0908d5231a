"""Table 3's markdown and the VFS-MB figures: a value trace of one MPC episode, a t-SNE of Z."""

import numpy as np

from envs.manip import skills as mskills
from experiments import runinfo
from vfs_jax.data import shards as S


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def table3_md(payload: dict) -> str:
    """Ours beside the paper's Table 3 (success rate over the evaluated start-goal pairs)."""
    paper = payload["paper"]
    cols = paper["columns"]
    reduced = {"smoke": " (SMOKE: a CI check of the plumbing, not a result)",
               "cpu": " (REDUCED: 1e5 transitions, small CNNs)"}.get(payload["preset"], "")
    lines = [f"# Table 3 (table-top MPC success), preset `{payload['preset']}`{reduced}", "",
             f"`{payload['command']}` on {runinfo.device_label(payload)}, commit {payload['commit']}, "
             f"{payload['date']}, wall {payload['wall_s'] / 60:.1f} min.", "",
             "| method | planner | " + " | ".join(f"{c} ours (95% CI) [first 20]" for c in cols) + " | "
             + " | ".join(f"{c} paper" for c in cols) + " |",
             "|---|---|" + "---|" * (2 * len(cols))]
    cost = lambda r: r.get("cost", "final")
    planner = lambda r: r["planner"] + r.get("budget_label", "")  # the preset's K and rounds unless it says
    keys = sorted({(r["method"], planner(r), cost(r)) for r in payload["rows"]})
    for method, label, c_ in keys:
        cells = []
        for c in cols:
            r = [x for x in payload["rows"] if (x["method"], planner(x), cost(x)) == (method, label, c_)
                 and x["task"].endswith(c)]
            if not r:
                cells.append("not run")
                continue
            lo, hi = r[0]["ci95"]
            cells.append(f"{r[0]['success']:.2f} ({lo:.2f}-{hi:.2f}) [{r[0]['success_first20']:.2f}], n={r[0]['n']}")
        ref = paper["rows"].get(method, [None] * len(cols))
        lines.append(f"| {method} | {label}, cost {c_} | " + " | ".join(cells) + " | "
                     + " | ".join("-" if v is None else f"{v:.2f}" for v in ref) + " |")
    runs = {}
    for r in payload["rows"]:  # the calls behind the rows, when more than this one wrote them
        if "run" in r:
            runs.setdefault((r["run"]["command"], r["run"]["commit"], r["run"]["date"]), set()).add(r["method"])
    if len(runs) > 1:
        lines += ["", "Rows by the call that measured them (merged, same preset):"]
        lines += [f"- {', '.join(sorted(m))}: `{c}`, commit {k}, {d}" for (c, k, d), m in runs.items()]
    missing = [k for k in paper["rows"] if k not in {m for m, _, _ in keys}]
    lines += ["", "Paper rows not run here: " + (", ".join(missing) if missing else "none") + ".", "",
              "Cost `final` is the paper's ||x_H - x_g||^2; `sum` sums the score along the sequence (prefers "
              "reaching the goal early). Oracle State scores object positions against the goal scene's."
              + (" `score held`: the score counts only the values the goal's Z reads as held relations "
                 "(`manip_methods.held_distance`), not the paper's squared error over all 90."
                 if any(r.get("score", "mse") != "mse" for r in payload["rows"]) else ""), ""]
    for task, info in payload["tasks"].items():
        reach = ", ".join(f"{k} {v['reached']}/{v['tried']}" for k, v in info["solver_reach"].items())
        lines.append(f"- {task}: H = {info['horizon']}, budget {info['budget']} skills, {info['episodes']} episodes; "
                     f"scripted solver reached the goal scene for {reach} (evaluated only where it did)."
                     + _trained_on(info))
    return "\n".join(lines) + "\n"


def _trained_on(info) -> str:
    """' Models trained on N transitions.' (the data a reduced run actually had), or '' for old tables."""
    n = sorted({m.get("train_transitions") for m in info.get("models", {}).values()} - {None})
    return f" Models trained on {' / '.join(f'{x:,}' for x in n)} transitions." if n else ""


def value_trace(path, eps, episode: int, task: str) -> None:
    """Each skill's value over one MPC episode, the executed skill marked (the paper's appendix figure)."""
    plt = _plt()
    z = np.asarray(eps.x)[:, episode]  # [budget + 1, 90]
    skills = np.asarray(eps.skills)[:, episode]
    steps = int(np.asarray(eps.skills_used)[episode])
    t_end = max(steps, 1)
    z = z[: t_end + 1]
    fig, ax = plt.subplots(figsize=(8, 3.6))
    live = np.flatnonzero(z.max(0) > 0.05)
    for j in live:
        ax.plot(range(len(z)), z[:, j], lw=0.8, alpha=0.6)
    for t in range(t_end):
        if skills[t] >= 0:
            ax.scatter([t], [z[t, skills[t]]], c="k", s=25, zorder=3)
            ax.annotate(mskills.skill_name(int(skills[t])).replace("MoveANearB", ""), (t, z[t, skills[t]]),
                        fontsize=6, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("high-level step")
    ax.set_ylabel("V_hat (90 skills; dots: executed)")
    ok = bool(np.asarray(eps.success)[episode])
    ax.set_title(f"{task}: VFS value trace of one MPC episode ({'solved' if ok else 'not solved'} in {steps} skills)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def tsne(path, method, folder, shard: int, task: str, n: int = 1000) -> None:
    """t-SNE of Z over a held-out shard's observations, coloured by the number of relations that hold."""
    from sklearn.manifold import TSNE

    from experiments.manip_methods import features_in_batches

    sh = S.read_shard(S.shard_path(folder, shard))
    flat = lambda k: sh[k].reshape(-1, *sh[k].shape[2:])[:n]
    z = features_in_batches(method, flat("rgb"), flat("depth"), flat("state"))
    holds = (flat("closed") >= 1 - 1e-6).sum(-1) // 2
    emb = TSNE(2, perplexity=min(30, max(2, len(z) // 4)), init="pca", random_state=0).fit_transform(z)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 4.4))
    sc = ax.scatter(emb[:, 0], emb[:, 1], c=holds, s=4, cmap="viridis")
    fig.colorbar(sc, label="relations that hold")
    ax.set_title(f"{task}: t-SNE of Z (held-out scenes)")
    ax.set_xticks([])
    ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def episode_gif(path, env, starts, eps, task: str, size=(240, 180), every: int = 20) -> str:
    """A GIF of the first solved episode (C MuJoCo offscreen render); says why when there is none or
    no GL context opens here."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    import jax

    from experiments import gif_manip

    ok = np.flatnonzero(np.asarray(eps.success) & (np.asarray(eps.skills_used) > 0))
    if not ok.size:
        return "no solved episode"
    i = int(ok[0])
    state = jax.tree.map(lambda x: np.asarray(x)[i], starts)
    try:
        frames, captions = gif_manip.record_episode(env, state, np.asarray(eps.skills)[:, i], size, every,
                                                    title=f"{task} VFS-MB ep {i}: ")
    except Exception as e:  # no EGL / OSMesa here
        return f"not rendered ({type(e).__name__}: {e})"
    gif_manip.write_gif(str(path), frames, captions, frame_ms=round(every * float(env.model.opt.timestep) * 1000))
    return str(path)
