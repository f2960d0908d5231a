"""Why VFS-MB episodes fail (a diagnostic): `train_manip`'s MPC rerun, each failed episode taken apart.

    python -m experiments.probe_manip_mpc [--preset cpu] [--task Tabletop-O5] [--planner cem] [--cost sum]
        [--json FILE]

Reloads the task's critics and VFS model as `train_manip` left them (run it first: nothing new is trained when
both are done), reruns its evaluation (`train_manip.evaluate`: the same start scenes, goals and keys) and, for
each failed episode, reports the goal kind, the required relations that hold at the end, the executed skills and
whether each succeeded, the planner's best cost and the true ||Z - Z_g||^2 after each step, the model's one-step
error, how far the critics' Z_g is from the closed-form values of the goal scene, and whether an object of the
goal scene rests on another.
Each failure gets one reading, the first that applies:
`goal misread` (the critics' Z_g is > 1 from the goal scene's values), `skill failed` (an executed skill
did not succeed), `reached in Z` (the end Z is within 0.05 of Z_g: the critics read the goal as met),
else `stuck` (the planner found no sequence the model scores closer).
"""

import argparse
import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

import envs.manip as manip
from envs.manip import core, goals
from envs.manip.cskill import CSkillStep
from envs.manip.env import vector_values
from experiments import manip_methods, runinfo
from experiments import train_manip as T
from experiments import train_manip_critics as TC
from vfs_jax.data import shards as S

MISREAD, REACHED_IN_Z = 1.0, 0.05


def failures(preset: str, task: str, planner: str, cost: str, out=None, data=None) -> dict:
    p = T.PRESETS[preset]
    out = pathlib.Path(out or f"runs/manip/{p.name}") / task
    data = TC.ensure_data(task, p.name, data)
    fitted = TC.fit(TC.PRESETS[p.name], task, "image", data, out / "critics" / "image")
    env = manip.make(task)
    step = CSkillStep(env)
    n = S.complete_shards(data)
    method = manip_methods.make("VFS", *fitted[:2], p.hidden, p.image_size, p.image_channels, p.image_hidden, None)
    params, _ = T.train_model(p, method, task, data, out, n - max(1, n // 10), n, T.critics_binding(fitted))
    horizon = p.task_horizon(task)
    starts, must, ends, kinds, _ = T.eval_tasks(env, step, p.episodes)
    observe = T.make_observe(env, method)
    ends_j = jax.tree.map(jnp.asarray, ends)
    goal_x, _ = observe(ends_j)
    goal_exact = vector_values(jax.vmap(lambda s: env.observe(s).vector())(ends_j))
    misread = np.asarray(((goal_x - goal_exact) ** 2).sum(-1))
    stacked = np.asarray((jax.vmap(lambda s: core.bottom_z(env.physics, s.data))(ends_j)[:, :goals.N] > 0.01)
                         & ends_j.present).any(-1)
    ok_steps, last = [], {}

    def on_step(t, states, info):
        ok_steps.append(np.asarray(info.success))
        last["states"] = states

    eps = T.evaluate(env, step, method, params, p.planner(planner, horizon, cost), jax.tree.map(jnp.asarray, starts),
                     must, goal_x, jax.random.PRNGKey(T.EVAL_SEED), 2 * horizon, on_step=on_step)  # Table 3's episodes
    x, skills = np.asarray(eps.x), np.asarray(eps.skills)
    dist = ((x - np.asarray(goal_x)[None]) ** 2).sum(-1)  # [budget + 1, n]
    pred = jax.vmap(lambda xx, o: method.model(params, xx, o))(jnp.asarray(x[:-1]), jnp.maximum(jnp.asarray(skills), 0))
    pred_err = ((np.asarray(pred) - x[1:]) ** 2).sum(-1)
    end = last["states"]
    xy = jax.vmap(lambda s: core.object_pos(env.physics, s.data))(end)[:, :goals.N, :2]
    near = np.asarray(jax.vmap(goals.near_matrix)(xy, end.present))
    r3 = lambda v: np.round(np.asarray(v, np.float64), 3).tolist()
    rows = []
    for i in np.flatnonzero(~np.asarray(eps.success)):
        ran = skills[:, i] >= 0
        failed_skill = bool((~np.stack(ok_steps)[:, i] & ran).any())
        reading = ("goal misread" if misread[i] > MISREAD else "skill failed" if failed_skill
                   else "reached in Z" if dist[-1, i] < REACHED_IN_Z else "stuck")
        req = np.triu(must[i])
        rows.append({"episode": int(i), "kind": goals.GOAL_KINDS[kinds[i]], "reading": reading,
                     "relations_held": f"{int((req & near[i]).sum())}/{int(req.sum())}",
                     "skills": skills[ran, i].tolist(), "skills_ok": np.stack(ok_steps)[ran, i].astype(int).tolist(),
                     "plan_cost": r3(np.asarray(eps.cost)[ran, i]),
                     "dist_to_goal_z": r3(dist[1:][ran, i]), "model_error": r3(pred_err[ran, i]),
                     "goal_z_error": round(float(misread[i]), 3), "goal_stacked": bool(stacked[i])})
    readings = [r["reading"] for r in rows]
    return {"preset": p.name, "task": task, "planner": planner, "cost": cost, "episodes": int(len(kinds)),
            "success": float(np.asarray(eps.success).mean()),
            "readings": {k: readings.count(k) for k in ("goal misread", "skill failed", "reached in Z", "stuck")},
            "goal_scenes_stacked": int(stacked.sum()), "goal_scenes_misread": int((misread > MISREAD).sum()),
            "failures": rows}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", choices=tuple(T.PRESETS), default="cpu")
    ap.add_argument("--task", default="Tabletop-O5", choices=manip.NAMES)
    ap.add_argument("--planner", default="cem", choices=("random", "cem", "mppi"))
    ap.add_argument("--cost", default="sum", choices=("final", "min", "sum"))
    ap.add_argument("--out", default=None, help="train_manip's --out (default runs/manip/<preset>)")
    ap.add_argument("--data", default=None, help="the task's shard folder (default data/manip/<task>/<preset>)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    res = failures(a.preset, a.task, a.planner, a.cost, a.out, a.data)
    print(f"{a.task} VFS {a.planner} cost {a.cost}: success {res['success']:.2f} over {res['episodes']}; failures by "
          f"reading {res['readings']}; goal scenes with a stacked object {res['goal_scenes_stacked']}, misread by "
          f"the critics {res['goal_scenes_misread']}", file=sys.stderr)
    for r in res["failures"]:
        print(json.dumps(r), file=sys.stderr)
    if a.json:
        pathlib.Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        command = " ".join(["python -m experiments.probe_manip_mpc", *(sys.argv[1:] if argv is None else argv)])
        runinfo.write_json(a.json, {**runinfo.meta("mujoco"), "command": command, **res})
    return res


if __name__ == "__main__":
    main()
