"""Held-out measurements of the learned skills and critics against the oracle, and their figures.

Per skill: success within tau of the learned policy against the oracle's from the same states, mean
steps against the oracle's BFS steps; the critic's mean |V_hat - return of the same policy|, mean
|V_hat - exact oracle value| and three-way accuracy (achieved / runnable / not runnable) against the
exact labels. A skill whose object never appears in the held-out states is reported untested.
"""

import jax
import jax.numpy as jnp
import numpy as np

from vfs_jax.repr.critics import classify, fit_thresholds, thresholds
from vfs_jax.rl.policy_eval import exact_labels, skill_returns
from vfs_jax.run import Ahead
from vfs_jax.skills import OraclePolicy, default_library
from vfs_jax.skills.executor import present
from vfs_jax.skills.oracle import exact_values
from vfs_jax.skills.starts import StartSampler, filled
from vfs_jax.vfs import skill_obs

BATCH = 250


def own_skills(policy, library) -> tuple[int, ...]:
    """The skill ids whose actions the policy chooses itself; the others run the oracle (a LearnedPolicy's
    given skills), so their executions equal the oracle's and are not repeated."""
    net = getattr(policy, "net", None)
    return tuple(net.skills) if net is not None else tuple(range(len(library)))


def _measure(policy, critics, cparams, states):
    lib = critics.library
    oret, osteps, osucc = skill_returns(states, OraclePolicy(lib), lib, critics.gamma)
    own = own_skills(policy, lib)
    ret, steps, succ = oret, osteps, osucc
    if own:
        mine = skill_returns(states, policy, lib, critics.gamma, skills=own)
        ret, steps, succ = (full.at[:, jnp.asarray(own)].set(m) for full, m in zip((oret, osteps, osucc), mine,
                                                                                  strict=True))
    v_hat = critics(cparams, skill_obs(states))
    exact = jax.vmap(lambda s: exact_values(s, lib, critics.gamma))(states)
    labels = exact_labels(states, lib)
    pres = jax.vmap(lambda s: jnp.stack([present(s, sk.obj) for sk in lib]))(states)
    return {"ret": ret, "steps": steps, "succ": succ, "oret": oret, "osteps": osteps, "osucc": osucc,
            "v_hat": v_hat, "exact": exact, "labels": labels, "present": pres}


def _batched(fn, states, n: int) -> dict:
    """`fn` over the first `n` states in batches of min(BATCH, n) (one compiled shape), concatenated on the
    host."""
    parts, b = [], min(BATCH, n)
    for i in range(0, n, b):
        idx = np.arange(i, min(i + b, n))
        idx = np.concatenate([idx, np.full(b - len(idx), idx[-1])])
        out = jax.device_get(fn(jax.tree.map(lambda x: x[idx], states)))
        parts.append({k: v[: min(b, n - i)] for k, v in out.items()})
    return {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}


def _bind(policy):
    return lambda pp: policy.with_params(pp) if hasattr(policy, "with_params") else policy


def _measure_jit(policy, critics):
    return jax.jit(lambda pp, cp, s: _measure(_bind(policy)(pp), critics, cp, s))


def measurer(policy, critics, cparams, fn=None):
    """`fn(states) -> dict`: the jitted `_measure` of a policy and critics (or `fn`, that program compiled
    ahead by `measure_ahead`). One compile serves the training thresholds and the held-out evaluation (same
    batch shape), where two programs compiled ~90 s in a smoke run."""
    f = fn or _measure_jit(policy, critics)
    return lambda s: f(getattr(policy, "params", ()), cparams, s)


def measure_ahead(policy, critics, policy_params, critic_params, pool, n: int | None = None):
    """`measurer`'s program compiled in the background (`run.Ahead`) for batches of min(BATCH, n) states
    (n: the pool's size) from abstract policy params, critic params and a state pool."""
    n = n or jax.tree.leaves(pool)[0].shape[0]
    s = jax.tree.map(lambda x: jax.ShapeDtypeStruct((min(BATCH, n),) + x.shape[1:], x.dtype), pool)
    return Ahead(_measure_jit(policy, critics), policy_params, critic_params, s)


def training_thresholds(policy, critics, cparams, states, n: int = 2000, measure=None):
    """Per-skill (lo, hi) fitted on training states: the critics' values against the three-way labels
    of the returns of the skills' own policies (the data the critics learn from, not the oracle).
    `measure`: a `measurer(policy, critics, cparams)` to share with `evaluate`."""
    n = min(n, int(jax.tree.leaves(states)[0].shape[0]))
    g = critics.gamma
    r = _batched(measure or measurer(policy, critics, cparams), states, n)
    exact = thresholds(g, int(max(s.tau for s in critics.library)))
    labels = np.asarray(classify(jnp.asarray(r["ret"]), *exact))
    return fit_thresholds(r["v_hat"], labels, exact)


def _confusion(labels, cls) -> list:
    """3 x 3 counts: exact label (0 not runnable, 1 runnable, 2 achieved) x the critic's reading."""
    return np.bincount(3 * labels + cls, minlength=9).reshape(3, 3).tolist()


def evaluate(p, policy, critics, cparams, key, lo=None, hi=None, measure=None) -> dict:
    """Held-out measurements (module docstring); the three-way reading uses (lo, hi), by default the
    critics' exact-class midpoints. The held-out pool has the training pool's shape where the preset's
    sizes match (smoke), so its walker programs are compiled once."""
    lib = default_library()
    sampler = StartSampler(p.tasks, p.walkers, p.held_out * len(p.tasks), size=getattr(p, "size", 25))
    st = filled(sampler, key)
    states, task = st.pool, np.asarray(st.pool_task)
    n = task.shape[0]
    r = _batched(measure or measurer(policy, critics, cparams), states, n)
    fitted = lo is not None
    if not fitted:
        lo, hi = critics.thresholds
    lo, hi = (np.broadcast_to(np.asarray(t, np.float32), (len(lib),)) for t in (lo, hi))
    cls = np.asarray(classify(jnp.asarray(r["v_hat"]), lo, hi))
    skills = {}
    for j, sk in enumerate(lib):
        seen = r["present"][:, j]
        row = {"kind": sk.kind, "states_with_object": int(seen.sum())}
        if not seen.any():
            skills[sk.name] = {**row, "tested": False, "note": "its object appears in no held-out state"}
            continue
        both = r["succ"][:, j] & r["osucc"][:, j]
        row.update(
            tested=True, success=float(r["succ"][:, j].mean()), oracle_success=float(r["osucc"][:, j].mean()),
            # None where the oracle never succeeds (e.g. Drop(ball): no held-out state carries the ball)
            success_ratio=float(r["succ"][:, j].sum() / r["osucc"][:, j].sum()) if r["osucc"][:, j].any() else None,
            mean_steps=float(r["steps"][both, j].mean()) if both.any() else None,
            oracle_steps=float(r["osteps"][both, j].mean()) if both.any() else None,
            critic_mae_return=float(np.abs(r["v_hat"][:, j] - r["ret"][:, j]).mean()),
            critic_mae_exact=float(np.abs(r["v_hat"][:, j] - r["exact"][:, j]).mean()),
            critic_accuracy=float((cls[:, j] == r["labels"][:, j]).mean()),
            critic_confusion=_confusion(r["labels"][:, j], cls[:, j]),
            thresholds=[float(lo[j]), float(hi[j])],
            per_task_success={t: [float(r["succ"][task == i, j].mean()), float(r["osucc"][task == i, j].mean())]
                              for i, t in enumerate(p.tasks)},
            # where the critic's misses are: its accuracy and confusion on each task's states
            per_task_critic={t: {"accuracy": float((cls[task == i, j] == r["labels"][task == i, j]).mean()),
                                 "confusion": _confusion(r["labels"][task == i, j], cls[task == i, j])}
                             for i, t in enumerate(p.tasks)},
        )
        skills[sk.name] = row
    rng = np.random.default_rng(0)
    sub = rng.choice(n, size=min(n, 600), replace=False)
    return {"held_out_states": int(n), "per_task": p.held_out, "tasks": list(p.tasks),
            "thresholds": {"lo": lo.tolist(), "hi": hi.tolist(),
                           "fitted_on": "training states" if fitted else "exact-class midpoints"},
            "gamma": critics.gamma, "skills": skills,
            "calibration": {"v_hat": np.round(r["v_hat"][sub], 4).tolist(), "ret": np.round(r["ret"][sub], 4).tolist()},
            "confusion_rows": "exact label (0 not runnable, 1 runnable, 2 achieved) x critic's reading"}


def figures(results, metrics, ghist, chist, preset):
    try:
        import matplotlib
    except ImportError:  # e.g. a device image without it: the metrics JSON is already written
        print("matplotlib not installed: no figures", flush=True)
        return
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
    ax[0].plot([h["chunk"] for h in ghist], [h["success"] for h in ghist])
    ax[0].set(xlabel="chunk", ylabel="training success (sampled actions)", title=f"GoTo A2C ({preset})")
    ax[1].semilogy([h["chunk"] for h in chist], [h["loss"] for h in chist])
    ax[1].set(xlabel="chunk", ylabel="critic MSE", title=f"critics ({preset})")
    fig.tight_layout()
    fig.savefig(results / "curves.png", dpi=90)
    plt.close(fig)
    lib = default_library()
    v, ret = np.asarray(metrics["calibration"]["v_hat"]), np.asarray(metrics["calibration"]["ret"])
    kinds = sorted({s.kind for s in lib})
    fig, ax = plt.subplots(1, len(kinds), figsize=(3 * len(kinds), 3), sharey=True)
    for a, kind in zip(ax, kinds, strict=True):
        cols = [j for j, s in enumerate(lib) if s.kind == kind]
        a.scatter(ret[:, cols].ravel(), v[:, cols].ravel(), s=3, alpha=0.3)
        a.plot([0, 1], [0, 1], "k--", lw=0.8)
        a.set(title=kind, xlabel="return of the skill's policy")
    ax[0].set_ylabel("V_hat")
    fig.suptitle(f"critic calibration on held-out states ({preset})")
    fig.tight_layout()
    fig.savefig(results / "calibration.png", dpi=90)
    plt.close(fig)
