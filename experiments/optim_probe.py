"""How far a DDQN run's optimizer moves its networks, read from two kept checkpoints: per kernel its norm, the
RMS of its recent gradients (centred RMSProp's sqrt(nu - mu^2)) beside sqrt(rms_eps), which bounds the update's
denominator from below, and how much the kernel changed between the checkpoints, relative to its norm.

    python -m experiments.optim_probe runs/maze/cpu/raw_learned/MultiRoom-N2-S4 [--chunk N] [--against M]

A gradient RMS far below sqrt(rms_eps) means the updates are SGD steps of lr * g / sqrt(rms_eps) (README, session 41).
"""

import argparse
import json
import pathlib

import jax
import numpy as np

from experiments.replay_probe import load


def _kernels(tree) -> dict:
    """{"a/b/kernel": array} of every kernel leaf of a params-shaped tree (run axis first)."""
    flat = jax.tree_util.tree_flatten_with_path(tree)[0]
    name = lambda path: "/".join(str(getattr(p, "key", getattr(p, "idx", p))) for p in path)
    return {name(p): np.asarray(v) for p, v in flat if name(p).endswith("kernel")}


def _moments(opt_state) -> tuple[dict, dict]:
    """(mu, nu) kernels of centred RMSProp's state, found by their field names anywhere in the optax chain."""
    found = {}

    def walk(x):  # optax's named tuples live, or orbax restores them as dicts
        fields = x._asdict() if hasattr(x, "_fields") else x if isinstance(x, dict) else None
        if fields is None:
            for v in x if isinstance(x, list | tuple) else ():
                walk(v)
            return
        for k, v in fields.items():
            if k in ("mu", "nu"):
                found[k] = _kernels(v)
            walk(v)

    walk(opt_state)
    if set(found) != {"mu", "nu"}:
        raise SystemExit("optim_probe: no centred RMSProp moments (mu, nu) in the checkpoint's optimizer state")
    return found["mu"], found["nu"]


def summary(tree, earlier=None, run: int = 0) -> list[dict]:
    """Per kernel of run `run`: its norm, gradient RMS (mean over elements of sqrt(nu - mu^2)) and, with `earlier`
    (another checkpoint's tree), the change since then relative to the norm."""
    mu, nu = _moments(tree["opt_state"])
    now = _kernels(tree["params"])
    before = _kernels(earlier["params"]) if earlier is not None else {}
    out = []
    for k, w in now.items():
        w = w[run]
        row = {"kernel": k, "norm": float(np.linalg.norm(w)),
               "grad_rms": float(np.sqrt(np.maximum(nu[k][run] - mu[k][run] ** 2, 0.0)).mean())}
        if k in before:
            row["rel_change"] = float(np.linalg.norm(w - before[k][run]) / max(row["norm"], 1e-12))
        out.append(row)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=pathlib.Path, help="a train_maze task folder (with checkpoints/, config.json)")
    ap.add_argument("--chunk", type=int, default=None, help="which kept checkpoint (default: the last)")
    ap.add_argument("--against", type=int, default=None, help="an earlier kept checkpoint to measure the change from")
    ap.add_argument("--json", type=pathlib.Path, default=None, help="also write the summary here")
    a = ap.parse_args(argv)
    tree, chunk, cfg = load(a.run_dir, a.chunk)
    earlier = load(a.run_dir, a.against)[0] if a.against is not None else None
    eps = cfg["ddqn"]["rms_eps"]
    res = summary(tree, earlier)
    print(f"{a.run_dir} at chunk {chunk}" + (f" against {a.against}" if earlier is not None else "")
          + f"; sqrt(rms_eps) = {eps ** 0.5:.3g}")
    for r in res:
        change = f", changed {r['rel_change']:.2e} of its norm" if "rel_change" in r else ""
        print(f"  {r['kernel']:45s} norm {r['norm']:8.3f}, gradient RMS {r['grad_rms']:.2e}{change}")
    if a.json:
        a.json.write_text(json.dumps({"run_dir": str(a.run_dir), "chunk": chunk, "against": a.against,
                                      "rms_eps": eps, "kernels": res}, indent=1))


if __name__ == "__main__":
    main()
