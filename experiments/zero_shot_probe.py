"""Why a zero-shot policy fails on a target (Table 2): per seed, its success on the test layouts with and
without a decision-time mask of the skills its critics read as not runnable (V_hat at or below the gate's
threshold; the policy was trained without it), and, for the greedy episodes that fail, the first no-op they
repeat: which skill, the Z it was picked at, the Q values there, and how often the source's replay held a state
the critics read the same way (the same skills above and below their thresholds).

    python -m experiments.zero_shot_probe runs/maze/s27/learned [--source KeyCorridorGoal-S6R3]
        [--targets MultiRoom-N4-S5,MultiRoom-N10-S4] [--json FILE]

It reads a finished `train_maze` folder (its config.json names the preset, DDQN config and skills) and trains
nothing. Without the mask its numbers are the Table 2 cells of the same checkpoint (same layouts and keys).
"""

import argparse
import dataclasses
import json
import pathlib
from collections import Counter

import jax
import jax.numpy as jnp
import numpy as np

import envs.maze as M
from experiments import train_maze as T
from vfs_jax.rl.ddqn import DDQNConfig
from vfs_jax.skills import available


def load_run(folder: pathlib.Path, source: str, skills_dir: str | None = None) -> T.TaskRun:
    """The `TaskRun` of `folder/source` exactly as it was trained (its config.json), restored, not trained."""
    cfg = json.loads((folder / source / "config.json").read_text())
    ddqn = DDQNConfig(**{**cfg["ddqn"], "hidden": tuple(cfg["ddqn"]["hidden"])})
    preset = dataclasses.replace(T.PRESETS[cfg["preset"]], ddqn=ddqn, sweep=tuple(cfg["sweep"]), seeds=cfg["seeds"],
                                 chunks=cfg["chunks"], schedule=(), task_hp=())
    skills = skills_dir or f"runs/skills/{cfg['preset']}"
    return T.TaskRun(preset, source, folder, cfg["base_seed"], critics=cfg["critics"], policies=cfg["policies"],
                     skills_dir=skills if "learned" in (cfg["critics"], cfg["policies"]) else "").train(stop_after=0)


def first_noops(tr: T.TaskRun, target: str, best: int, mask: bool = False, decisions: int = 60) -> dict:
    """Greedy episodes on the target (`mask`: over the skills above their thresholds only): for the ones that fail,
    the skill of their first no-op, the mean Z there (the coordinates above 0.005) and the mean Q of the target's
    skills."""
    env = M.make(target)
    layouts = tr.test_layouts(target)
    trn = dataclasses.replace(tr.trainer, env=env)
    names = [s.name for s in trn.library]
    allowed = np.asarray(available(trn.library, env.objects))
    act, execute = jax.jit(trn.act), jax.jit(trn.execute_batch)
    n = tr.p.layouts
    skills, zs, qs = Counter(), [], []
    for run in np.nonzero(tr.cfg_of_run[: tr.n_real] == best)[0]:
        p = jax.tree.map(lambda x: x[run], tr.state.params)
        s, done, ok = layouts, np.zeros(n, bool), np.zeros(n, bool)
        first = [None] * n
        for _ in range(decisions):
            q, z = act(p, s)
            ok_a = allowed & np.asarray(trn._above_gate(z)) if mask else allowed
            a = jnp.argmax(jnp.where(ok_a, q, -jnp.inf), axis=-1)
            res = execute(s, a, z)
            live = ~done
            for i in np.nonzero(live & ~np.asarray(res.ran))[0]:
                if first[i] is None:
                    first[i] = (names[int(a[i])], np.asarray(z[i]), np.asarray(q[i]))
            s = jax.tree.map(lambda new, old: jnp.where(jnp.asarray(live).reshape((n,) + (1,) * (new.ndim - 1)),
                                                        new, old), res.state, s)
            ok |= live & np.asarray(res.terminated & (res.reward > 0))
            done |= live & np.asarray(res.done)
            if done.all():
                break
        for i in np.nonzero(~ok)[0]:
            if first[i] is not None:
                skills[first[i][0]] += 1
                zs.append(first[i][1])
                qs.append(first[i][2])
    if not zs:
        return {"failed_with_noop": 0}
    z, q = np.mean(zs, axis=0), np.mean(qs, axis=0)
    patterns = Counter(tuple(bool(x) for x in row) for row in np.asarray(trn._above_gate(np.stack(zs))))
    return {"failed_with_noop": len(zs), "first_noop_skill": dict(skills),
            "mean_z": {names[k]: round(float(z[k]), 3) for k in range(len(names)) if z[k] > 0.005},
            "mean_q": {names[k]: round(float(q[k]), 3) for k in range(len(names)) if allowed[k]},
            "pattern": [names[k] for k, up in enumerate(patterns.most_common(1)[0][0]) if up],
            "pattern_share_of_failures": patterns.most_common(1)[0][1] / len(zs),
            "pattern_in_source_replay": replay_share(tr, trn, np.asarray(patterns.most_common(1)[0][0]))}


def replay_share(tr: T.TaskRun, trn, pattern) -> float | None:
    """The share of the source's replay states (every run and env group) whose critics read `pattern` (bool[k]:
    which skills are above their thresholds); None for a replay of observations."""
    z = np.asarray(tr.state.buffer.data["z"])
    if z.ndim != 4 or z.shape[-1] != len(pattern):
        return None
    size = np.asarray(tr.state.buffer.size)  # [runs, groups]
    held = [z[r, g, : size[r, g]] for r in range(tr.n_real) for g in range(z.shape[1])]
    states = np.concatenate(held)
    return float(np.mean(np.all(np.asarray(trn._above_gate(states)) == pattern, axis=-1)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=pathlib.Path, help="a train_maze --out sub-folder, e.g. runs/maze/cpu/learned")
    ap.add_argument("--source", default="KeyCorridorGoal-S6R3")
    ap.add_argument("--targets", default="MultiRoom-N4-S5,MultiRoom-N10-S4")
    ap.add_argument("--skills", default=None, help="train_skills folder (default runs/skills/<preset>)")
    ap.add_argument("--json", type=pathlib.Path, default=None)
    a = ap.parse_args(argv)
    if not (a.folder / a.source / "config.json").exists():
        raise SystemExit(f"zero_shot_probe: no trained {a.source} under {a.folder}")
    bad = [t for t in a.targets.split(",") if t not in T.TABLE1]
    if bad:
        raise SystemExit(f"--targets: unknown {bad}; valid: {', '.join(T.TABLE1)}")
    tr = load_run(a.folder, a.source, a.skills)
    best = tr.best_config()
    out = {"folder": str(a.folder), "source": a.source, "chunks_trained": len(tr.history), "targets": {}}
    for t in a.targets.split(","):
        row = {f"{'mask' if m else 'no_mask'}_eps_{e}": tr.evaluate(t, best, e, "target", mask=m)["per_seed"]
               for m in (False, True) for e in (0.05, 0.0)}
        row["greedy_failures"] = first_noops(tr, t, best)
        row["greedy_failures_mask"] = first_noops(tr, t, best, mask=True)
        out["targets"][t] = row
        for k, v in row.items():
            print(f"{t} {k}: {v if k.startswith('greedy_failures') else f'{np.mean(v):.2f} per seed {v}'}")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
