"""What a DDQN run was doing when it was checkpointed, read from its replay: per run, the share of rewarded
transitions and of no-ops, and per skill how often Q picks it greedily, what it cost and how often it
changed nothing. It is how the seeds that never learn were diagnosed (README, DDQN section: greedy no-op
loops).

    python -m experiments.replay_probe runs/maze/cpu/learned/MultiRoom-N10-S4 [--chunk N] [--last 6400]

A no-op is a transition whose Z' equals Z (a skill that did not run leaves the state, and so Z, unchanged). A run
of an encoder trained with the DDQN (Raw, VAE, CURL) keeps observations: there a no-op is an unchanged observation,
and Q reads the checkpoint's own encoder. Frozen encoders (AE, CPC, VFS + X) keep their codes, read as Z is.
"""

import argparse
import json
import pathlib

import jax
import numpy as np
import orbax.checkpoint as ocp

from vfs_jax.repr.online import KINDS, OnlineEncoder
from vfs_jax.rl.ddqn import QNetwork
from vfs_jax.skills.library import default_library
from vfs_jax.vfs import SkillObs


def load(run_dir: pathlib.Path, chunk: int | None = None):
    """(the checkpoint's tree as numpy arrays, its chunk, the run's config.json) of `run_dir`."""
    ckpts = run_dir / "checkpoints"
    steps = sorted(int(p.name) for p in ckpts.iterdir() if p.name.isdigit()) if ckpts.is_dir() else []
    if not steps:
        raise SystemExit(f"replay_probe: no checkpoints under {ckpts}")
    if chunk is None:
        chunk = steps[-1]
    elif chunk not in steps:
        raise SystemExit(f"replay_probe: --chunk {chunk} not kept; kept: {steps}")
    tree = ocp.StandardCheckpointer().restore((ckpts / str(chunk) / "default").resolve())
    return tree, chunk, json.loads((run_dir / "config.json").read_text())


def _q_fn(net: QNetwork, online: OnlineEncoder | None):
    """params, x -> Q [n, k] of replay inputs `x` (Z, or observations read by the run's own encoder)."""
    if online is None:
        return jax.jit(net.apply)
    return jax.jit(lambda p, obs: net.apply(p["q"], online(p["repr"], obs)))


def probe(tree, hidden, last: int, online: OnlineEncoder | None = None) -> list[dict]:
    """Per run: the last `last` transitions of env group 0's replay, summarized (see the module docstring).
    `online`: the run's encoder where its replay holds observations (`config.json`'s repr: raw, vae, curl)."""
    data = tree["buffer"]["data"]
    holds_obs = isinstance(data["z"], dict)
    if holds_obs != (online is not None):
        raise SystemExit(f"replay_probe: this replay holds {'observations' if holds_obs else 'Z'}, but the run's "
                         f"config names {'an online encoder' if online is not None else 'no online encoder'}")
    if not holds_obs and data["z"].ndim != 4:
        raise SystemExit(f"replay_probe: expected Z of shape [runs, groups, capacity, k], got {data['z'].shape}")
    names = [s.name for s in default_library()]
    q_fn = _q_fn(QNetwork(tuple(hidden), len(names)), online)
    out = []
    for run in range(data["a"].shape[0]):
        cap = data["a"].shape[-1]
        n = min(last, int(tree["buffer"]["size"][run, 0]))
        idx = (int(tree["buffer"]["pos"][run, 0]) - 1 - np.arange(n)) % cap
        pick = lambda field: jax.tree.map(lambda v: np.asarray(v[run, 0][idx]), data[field])
        z, z2, a, k, r = (pick(f) for f in ("z", "z2", "a", "k", "r"))
        if holds_obs:
            noop = np.all([np.all(u.reshape(n, -1) == v.reshape(n, -1), -1) for u, v in
                           zip(jax.tree.leaves(z), jax.tree.leaves(z2), strict=True)], 0)
            z = SkillObs(image=z["image"], carrying=z["carrying"])
        else:
            noop = np.abs(z2 - z).max(-1) < 1e-6
        params = jax.tree.map(lambda v: v[run], tree["params"])
        q = np.concatenate([np.asarray(q_fn(params, jax.tree.map(lambda v: v[i: i + 1024], z)))
                            for i in range(0, n, 1024)])
        greedy = q.argmax(-1)
        skills = []
        for o, name in enumerate(names):
            taken = a == o
            skills.append({"skill": name, "greedy_share": float(np.mean(greedy == o)),
                           "taken_share": float(taken.mean()),
                           "mean_steps": float(k[taken].mean()) if taken.any() else None,
                           "noop_share": float(noop[taken].mean()) if taken.any() else None,
                           "q_mean": float(q[:, o].mean())})
        out.append({"run": run, "transitions": n, "rewarded": float(np.mean(r > 0)), "noop": float(noop.mean()),
                    "mean_steps": float(k.mean()), "q_std_over_states": float(q.std(0).mean()), "skills": skills})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=pathlib.Path, help="a train_maze task folder (with checkpoints/, config.json)")
    ap.add_argument("--chunk", type=int, default=None, help="which kept checkpoint (default: the last)")
    ap.add_argument("--last", type=int, default=6400, help="transitions to read, newest first (default: 6400)")
    ap.add_argument("--json", type=pathlib.Path, default=None, help="also write the summary here")
    a = ap.parse_args(argv)
    if a.last < 1:
        raise SystemExit("--last must be >= 1")
    tree, chunk, cfg = load(a.run_dir, a.chunk)
    kind, dim = cfg.get("repr", "vfs"), cfg.get("repr_dim", 13)
    res = probe(tree, cfg["ddqn"]["hidden"], a.last, OnlineEncoder(kind, dim) if kind in KINDS else None)
    print(f"{a.run_dir} at chunk {chunk}")
    for r in res:
        print(f"run {r['run']}: last {r['transitions']} transitions: rewarded {r['rewarded']:.4f}, "
              f"no-ops {r['noop']:.2f}, mean steps {r['mean_steps']:.2f}, "
              f"Q spread over states {r['q_std_over_states']:.4f}")
        for s in r["skills"]:
            if s["greedy_share"] >= 0.05:
                noop = s["noop_share"] if s["noop_share"] is not None else float("nan")
                print(f"   greedy {s['skill']:12s} in {s['greedy_share']:.2f} of states: taken {s['taken_share']:.2f}, "
                      f"no-op {noop:.2f}, Q {s['q_mean']:.3f}")
    if a.json:
        a.json.write_text(json.dumps({"run_dir": str(a.run_dir), "chunk": chunk, "runs": res}, indent=1))


if __name__ == "__main__":
    main()
