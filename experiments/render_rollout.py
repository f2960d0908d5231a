"""A figure of one oracle rollout: the maze after each skill, with Z(s) as a bar chart beside it.

    python -m experiments.render_rollout --task KeyCorridor-S3R3 --seed 0 --out docs/rollout_keycorridor.png
"""

import argparse

import jax
import numpy as np

import envs.maze as M
from vfs_jax.skills import OraclePolicy, default_library, exact_values, execute
from vfs_jax.skills.scripted import scripted_choice


def rollout(task: str, seed: int, max_skills: int = 30):
    env = M.make(task)
    lib = default_library()
    values = jax.jit(lambda s: exact_values(s, lib))
    ex = jax.jit(lambda s, k: execute(env, s, k, OraclePolicy(lib), lib))
    s = env.reset(jax.random.PRNGKey(seed))
    frames = []
    for _ in range(max_skills):
        z = values(s)
        k = int(scripted_choice(z, lib))
        frames.append((np.asarray(env.render(s, 16)), np.asarray(z), lib[k].name))
        r = ex(s, k)
        s = r.state
        if bool(r.done):
            frames.append((np.asarray(env.render(s, 16)), np.asarray(values(s)), "done"))
            break
    return frames, [sk.name for sk in lib]


def main(argv=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--task", default="KeyCorridor-S3R3")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="rollout.png")
    p.add_argument("--max-skills", type=int, default=30)
    a = p.parse_args(argv)
    frames, names = rollout(a.task, a.seed, a.max_skills)
    cols = 5
    rows = -(-len(frames) // cols)
    fig, axes = plt.subplots(rows, 2 * cols, figsize=(2.4 * cols * 2, 2.3 * rows), squeeze=False,
                             gridspec_kw={"width_ratios": [1.0, 0.8] * cols})
    for ax in axes.flat:
        ax.axis("off")
    for j, (img, z, skill) in enumerate(frames):
        im_ax, bar_ax = axes[j // cols, 2 * (j % cols)], axes[j // cols, 2 * (j % cols) + 1]
        im_ax.imshow(img)
        im_ax.set_title(f"{j}: next {skill}", fontsize=8)
        bar_ax.axis("on")
        bar_ax.barh(range(len(z)), z, color="tab:blue")
        bar_ax.set_xlim(0, 1)
        bar_ax.set_yticks(range(len(z)))
        bar_ax.set_yticklabels(names, fontsize=5)
        bar_ax.invert_yaxis()
        bar_ax.tick_params(axis="x", labelsize=5)
    fig.suptitle(f"{a.task} (seed {a.seed}): maze and Z(s) before each skill", fontsize=9)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out} ({len(frames)} frames)")


if __name__ == "__main__":
    main()
