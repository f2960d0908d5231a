"""The best SPL any high-level policy over the oracle skills can reach: a shortest-path search over skills.

    python -m experiments.skill_optimum --tasks KeyCorridorGoal-S3R3,KeyCorridorGoal-S6R3 --episodes 50 \
        --json docs/skill_optimum_cpu.json

The skills are deterministic, so the states that skill sequences reach from a layout form a graph whose
edges cost low-level steps. A label-correcting search (rounds of one skill choice each, every state kept
at its cheapest cost, a path dropped once it costs more than the best finish found) gives the fewest
low-level steps that end the episode in success over all sequences of up to `--depth` skills. A skill that
cannot run is a one-step no-op, which never shortens a path, so it is skipped. SPL over these skills =
BFS-optimal primitive steps (`envs.maze.bfs.optimal_steps`) / that minimum: the ceiling of any high-level
policy, learned or scripted, over this library. Each round runs the 13 skills from every frontier state in
one jitted, vmapped call; the bookkeeping (hashing states) is on the host.
"""

import argparse
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

import envs.maze as M
from envs.maze.bfs import optimal_steps
from experiments import oracle_ceiling, runinfo
from vfs_jax.skills import OraclePolicy, default_library, execute


def _expander(env, library, policy):
    """jit(states[n]) -> per skill (state', steps, ran, success, done), each stacked [k, n, ...]."""
    k = len(library)

    def run(states):
        outs = [jax.vmap(lambda s, o=o: execute(env, s, o, policy, library))(states) for o in range(k)]
        r = jax.tree.map(lambda *x: jnp.stack(x), *outs)
        return r.state, r.steps, r.ran, r.terminated & (r.reward > 0), r.done

    return jax.jit(run)


def _key(state, i):
    """Hashable identity of state i of a batch (the layout, objects, agent pose and carried object; the step
    count is the path's cost, kept beside it)."""
    return (np.asarray(state.grid[i]).tobytes(), tuple(np.asarray(state.agent_pos[i])), int(state.agent_dir[i]),
            tuple(np.asarray(state.carrying[i])))


def _expand_all(expand, frontier, batch: int):
    """`expand` over the frontier's states in slices of `batch` (the last one padded): one compiled shape."""
    parts = []
    for i in range(0, len(frontier), batch):
        part = [f[1] for f in frontier[i:i + batch]]
        part += [part[-1]] * (batch - len(part))
        parts.append(jax.device_get(expand(jax.tree.map(lambda *x: jnp.stack(x), *part))))
    return jax.tree.map(lambda *x: np.concatenate(x, axis=1), *parts)  # [k, n padded up, ...]


def search(name: str, episodes: int, seed: int = 0, depth: int = 40, progress: bool = True,
           batch: int = 256) -> dict:
    env = M.make(name)
    library = default_library()
    expand = _expander(env, library, OraclePolicy(library))
    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)  # the layouts `oracle_ceiling` scores
    starts = jax.vmap(env.reset)(keys)
    opt = np.asarray(jax.vmap(lambda s: optimal_steps(s, env.plan))(starts))
    best = np.full(episodes, np.inf)  # fewest low-level steps to a successful end, per layout
    seen = [dict() for _ in range(episodes)]  # state key -> cheapest cost, per layout
    frontier = [(e, jax.tree.map(lambda x, e=e: x[e], starts), 0) for e in range(episodes)]
    rounds, t0 = 0, time.perf_counter()
    bar = tqdm(total=depth, desc=f"skill optimum {name}", disable=not progress)
    while frontier and rounds < depth:
        st, steps, ran, succ, done = _expand_all(expand, frontier, batch)
        nxt = []
        for i, (e, _, cost) in enumerate(frontier):
            for o in range(len(library)):
                if not ran[o, i]:
                    continue
                c = cost + int(steps[o, i])
                if c >= best[e]:
                    continue
                if succ[o, i]:
                    best[e] = c
                    continue
                if done[o, i]:
                    continue  # ended without success (e.g. truncated)
                s_o = jax.tree.map(lambda x, o=o: x[o], st)
                key = _key(s_o, i)
                if seen[e].get(key, np.inf) <= c:
                    continue
                seen[e][key] = c
                nxt.append((e, jax.tree.map(lambda x, i=i: x[i], s_o), c, key))
        # drop entries superseded within this round (a later, cheaper path to the same state)
        frontier = [(e, s, c) for e, s, c, key in nxt if seen[e][key] == c and c < best[e]]
        rounds += 1
        bar.update(1)
        bar.set_postfix(frontier=len(frontier), solved=int(np.isfinite(best).sum()))
    bar.close()
    found = np.isfinite(best)
    spl = np.where(found, opt / np.maximum(np.where(found, best, 1), opt), 0.0)
    return {"task": name, "episodes": episodes, "solved": float(found.mean()), "rounds": rounds,
            "exhausted": not frontier, "mean_optimal_steps": float(opt.mean()),
            "mean_best_skill_steps": float(best[found].mean()) if found.any() else None,
            "spl_ceiling": float(spl.mean()), "states_visited": int(sum(len(s) for s in seen)),
            "seconds": time.perf_counter() - t0,
            "per_layout": {"optimal_steps": opt.tolist(), "best_skill_steps": [float(b) for b in best],
                           "spl": spl.tolist()}}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tasks", default="KeyCorridorGoal-S3R3,KeyCorridorGoal-S6R3")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--depth", type=int, default=40, help="most skill choices per sequence")
    p.add_argument("--batch", type=int, default=256, help="frontier states per compiled call")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    if min(a.episodes, a.depth, a.batch) < 1:
        raise SystemExit(f"--episodes, --depth and --batch must be >= 1, got {a.episodes}, {a.depth}, {a.batch}")
    tasks = a.tasks.split(",")
    valid = tuple(dict.fromkeys(M.PAPER_TASKS + M.GOAL_TASKS))
    bad = [t for t in tasks if t not in valid]
    if bad:
        raise SystemExit(f"--tasks: unknown {bad}; valid: {', '.join(valid)}")
    info = runinfo.meta()
    rows = []
    print("| task | layouts | solved | BFS-optimal steps | fewest steps over skill sequences | SPL ceiling "
          "| scripted policy's SPL, same layouts | rounds |\n|---|---|---|---|---|---|---|---|")
    for name in tasks:
        r = search(name, a.episodes, a.seed, a.depth, batch=a.batch)
        r["scripted_spl"] = oracle_ceiling.run_task(name, a.episodes, a.seed)["spl"]  # the same keys, so layouts
        rows.append(r)
        best = "-" if r["mean_best_skill_steps"] is None else f"{r['mean_best_skill_steps']:.1f}"
        print(f"| {name} | {r['episodes']} | {r['solved']:.2f} | {r['mean_optimal_steps']:.1f} | {best} "
              f"| {r['spl_ceiling']:.3f} | {r['scripted_spl']:.3f} "
              f"| {r['rounds']}{'' if r['exhausted'] else ' (depth cap)'} |", flush=True)
        runinfo.write_json(a.json, {**info, "command": "python -m experiments.skill_optimum " + " ".join(
            argv if argv is not None else sys.argv[1:]), "rows": rows})
    return rows


if __name__ == "__main__":
    main()
