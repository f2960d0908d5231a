"""What a DDQN run was doing when it was checkpointed, read from its replay: per run, the share of rewarded
transitions and of no-ops, and per skill how often Q picks it greedily, what it cost and how often it
changed nothing. It is how the seeds that never learn were diagnosed (README, DDQN section: greedy no-op
loops).

    python -m experiments.replay_probe runs/maze/cpu/learned/MultiRoom-N10-S4 [--chunk N] [--last 6400]
        [--skills runs/skills/cpu]

A no-op is a transition whose Z' equals Z (a skill that did not run leaves the state, and so Z, unchanged). A run
of an encoder trained with the DDQN (Raw, VAE, CURL) keeps observations: there a no-op is an unchanged observation,
and Q reads the checkpoint's own encoder. Frozen encoders (AE, CPC, VFS + X) keep their codes, read as Z is.
With `--skills` (an online run), it also asks whether the encoder's embedding X carries what VFS reads: the held-out
R^2 of a ridge read-out of Z (those skills' critics on the same observations) from X, beside the same read-out from a
freshly initialized encoder of that kind (what training added to random features).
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


def decodable(x, z, ridge: float = 1e-3) -> float:
    """Held-out R^2 of `z` [n, k] from `x` [n, d] by ridge regression on standardized x with a bias. A replay
    repeats states (a no-op stores its state again), so the rows are first cut to distinct (x, z) pairs in replay
    order; the read-out is fitted on the first half of those and scored on the second."""
    x, z = np.asarray(x, np.float64), np.asarray(z, np.float64)
    if x.ndim != 2 or z.ndim != 2 or len(x) != len(z):
        raise ValueError(f"decodable needs x [n, d] and z [n, k] with the same n, got {x.shape} and {z.shape}")
    first = np.sort(np.unique(np.c_[x, z], axis=0, return_index=True)[1])
    x, z = x[first], z[first]
    if len(x) < 4:
        raise ValueError(f"decodable needs at least 4 distinct (x, z) rows, got {len(x)}")
    m = len(x) // 2
    mu, sd = x[:m].mean(0), x[:m].std(0) + 1e-8
    a = np.c_[(x - mu) / sd, np.ones(len(x))]
    w = np.linalg.solve(a[:m].T @ a[:m] + ridge * m * np.eye(a.shape[1]), a[:m].T @ z[:m])
    test = z[m:]
    total = ((test - test.mean(0)) ** 2).sum()
    return float(1.0 - ((test - a[m:] @ w) ** 2).sum() / total) if total > 0 else float("nan")


def _batched(fn, obs, n: int):
    """fn(obs) over `n` observations (or codes) in batches of 1,024, as one numpy array."""
    return np.concatenate([np.asarray(fn(jax.tree.map(lambda v: v[i: i + 1024], obs))) for i in range(0, n, 1024)])


def probe(tree, hidden, last: int, online: OnlineEncoder | None = None, z_of=None) -> list[dict]:
    """Per run: the last `last` transitions of env group 0's replay, summarized (see the module docstring).
    `online`: the run's encoder where its replay holds observations (`config.json`'s repr: raw, vae, curl).
    `z_of`: obs -> Z (the skills' critics), for an online run: adds the read-out of Z from the embedding."""
    if z_of is not None and online is None:
        raise SystemExit("replay_probe: --skills reads Z from an online encoder's observations; this run keeps Z or "
                         "codes itself")
    data = tree["buffer"]["data"]
    holds_obs = isinstance(data["z"], dict)
    if holds_obs != (online is not None):
        raise SystemExit(f"replay_probe: this replay holds {'observations' if holds_obs else 'Z'}, but the run's "
                         f"config names {'an online encoder' if online is not None else 'no online encoder'}")
    if not holds_obs and data["z"].ndim != 4:
        raise SystemExit(f"replay_probe: expected Z of shape [runs, groups, capacity, k], got {data['z'].shape}")
    names = [s.name for s in default_library()]
    q_fn = _q_fn(QNetwork(tuple(hidden), len(names)), online)
    if z_of is not None:  # the embedding and a fresh encoder's params, once for every run
        emb, fresh = jax.jit(online), online.init(jax.random.PRNGKey(0))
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
        q = _batched(lambda o: q_fn(params, o), z, n)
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
        if z_of is not None:
            x = _batched(lambda o: emb(params["repr"], o), z, n)
            x0 = _batched(lambda o: emb(fresh, o), z, n)
            zz = _batched(z_of, z, n)
            out[-1].update(x_std_over_states=float(x.std(0).mean()), fresh_x_std_over_states=float(x0.std(0).mean()),
                           z_std_over_states=float(zz.std(0).mean()), z_from_x_r2=decodable(x, zz),
                           z_from_fresh_x_r2=decodable(x0, zz))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=pathlib.Path, help="a train_maze task folder (with checkpoints/, config.json)")
    ap.add_argument("--chunk", type=int, default=None, help="which kept checkpoint (default: the last)")
    ap.add_argument("--last", type=int, default=6400, help="transitions to read, newest first (default: 6400)")
    ap.add_argument("--json", type=pathlib.Path, default=None, help="also write the summary here")
    ap.add_argument("--skills", default=None, help="an online run's skills folder (train_skills --out): also read Z "
                    "off the embedding (the module docstring)")
    a = ap.parse_args(argv)
    if a.last < 1:
        raise SystemExit("--last must be >= 1")
    tree, chunk, cfg = load(a.run_dir, a.chunk)
    kind, dim = cfg.get("repr", "vfs"), cfg.get("repr_dim", 13)
    z_of = None
    if a.skills is not None:
        from experiments.train_maze import skills_fingerprint
        from vfs_jax.skills.bundle import load_skills

        if cfg.get("skills") and cfg["skills"] != skills_fingerprint(a.skills):
            raise SystemExit(f"replay_probe: {a.skills} holds other skills than the run's ({cfg['skills']})")
        crit, cparams = load_skills(a.skills).embed()
        z_of = jax.jit(lambda obs: crit(cparams, obs))
    res = probe(tree, cfg["ddqn"]["hidden"], a.last, OnlineEncoder(kind, dim) if kind in KINDS else None, z_of)
    print(f"{a.run_dir} at chunk {chunk}")
    for r in res:
        print(f"run {r['run']}: last {r['transitions']} transitions: rewarded {r['rewarded']:.4f}, "
              f"no-ops {r['noop']:.2f}, mean steps {r['mean_steps']:.2f}, "
              f"Q spread over states {r['q_std_over_states']:.4f}")
        if "z_from_x_r2" in r:
            print(f"   Z read off the embedding: held-out R^2 {r['z_from_x_r2']:.3f} (a fresh encoder's "
                  f"{r['z_from_fresh_x_r2']:.3f}); X spread {r['x_std_over_states']:.4f} (fresh "
                  f"{r['fresh_x_std_over_states']:.4f}), Z spread {r['z_std_over_states']:.4f}")
        for s in r["skills"]:
            if s["greedy_share"] >= 0.05:
                noop = s["noop_share"] if s["noop_share"] is not None else float("nan")
                print(f"   greedy {s['skill']:12s} in {s['greedy_share']:.2f} of states: taken {s['taken_share']:.2f}, "
                      f"no-op {noop:.2f}, Q {s['q_mean']:.3f}")
    if a.json:
        a.json.write_text(json.dumps({"run_dir": str(a.run_dir), "chunk": chunk, "runs": res}, indent=1))


if __name__ == "__main__":
    main()
