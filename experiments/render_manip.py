"""A figure of MoveANearB skills as the JAX camera sees them: the scene before and after each skill.

    python -m experiments.render_manip --task Tabletop-O5 --seed 0 --skills 3 --out docs/manip_skills.png
"""

import argparse

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import envs.manip as manip  # noqa: E402
from envs.manip.skills import FAILURES, random_valid_skill  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="Tabletop-O5")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--skills", type=int, default=3)
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--out", default="docs/manip_skills.png")
    a = p.parse_args()
    env = manip.make(a.task, image_size=a.size)
    render, step = jax.jit(env.render), jax.jit(env.step)
    key = jax.random.PRNGKey(a.seed)
    state = jax.jit(env.reset)(key)
    fig, axes = plt.subplots(1, a.skills + 1, figsize=(3 * (a.skills + 1), 3.3))
    axes[0].imshow(render(state)[0])
    axes[0].set_title("start", fontsize=9)
    for i in range(a.skills):
        key, sub = jax.random.split(key)
        skill = int(random_valid_skill(sub, state.present))
        state, info = step(state, skill)
        axes[i + 1].imshow(render(state)[0])
        result = "ok" if bool(info.success) else FAILURES[int(info.failure)]
        axes[i + 1].set_title(f"{manip.skill_name(skill)}\ngap {float(info.gap) * 100:.1f} cm: {result}", fontsize=8)
    for ax in axes:
        ax.axis("off")
    title = f"{a.task}, seed {a.seed}: {a.size}x{a.size} RGB from envs.manip.render (image up = away from the arm)"
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(a.out, dpi=100)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
