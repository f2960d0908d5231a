"""An animated GIF of MoveANearB skills, rendered offscreen by C MuJoCo (EGL by default, `MUJOCO_GL`).

    python -m experiments.gif_manip --task Tabletop-O5 --seed 1 --skills 3 --out docs/manip_skills.gif

MJX stays the simulator of record: each control step runs in MJX, and its frames come from a C MuJoCo
replay of that control step started from the MJX state (same model, welds and ramped targets; the two
agree within millimetres, `tests/manip/test_scene.py`), one frame every `--every` physics steps.
"""

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image, ImageDraw  # noqa: E402

import envs.manip as manip  # noqa: E402
from envs.manip import core, goals, reference, skills  # noqa: E402

HOLD_FRAMES = 8  # the last frames of each skill show its final gap


def camera(view: str) -> mujoco.MjvCamera:
    """A three-quarter view of the table from the far side ("front"), or the scene's overhead camera."""
    cam = mujoco.MjvCamera()
    if view == "overhead":
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = 0
    else:
        cam.lookat[:] = (0.5, 0.0, 0.05)
        cam.distance, cam.azimuth, cam.elevation = 1.2, 195.0, -50.0
    return cam


def record(env: manip.Env, key: jax.Array, n_skills: int, size: tuple[int, int], every: int, view: str):
    """Frames (uint8 [H, W, 3]), per-frame captions, and the largest C-vs-MJX qpos gap at the end of a
    control step, for `n_skills` random valid skills from a reset."""
    reset, switch = jax.jit(env.reset), jax.jit(lambda s, on: core.suction(env.physics, s, on))
    plan = jax.jit(lambda s, k: skills.control_actions(env.physics, s, *skills.skill_objects(k)))
    ctrl = jax.jit(env.step_control)
    renderer = mujoco.Renderer(env.model, height=size[1], width=size[0])
    cam = camera(view)
    key, sub = jax.random.split(key)
    state = reset(sub)
    frames, captions, steps, drift = [], [], [0], 0.0
    try:
        for n in range(n_skills):
            key, sub = jax.random.split(key)
            skill = skills.random_valid_skill(sub, state.present)
            a, b = (int(x) for x in skills.skill_objects(skill))
            caption = f"{n + 1}/{n_skills} {manip.skill_name(int(skill))}"
            for act in np.asarray(plan(state, skill)):
                m, d = reference.to_mujoco(env.physics, switch(state, jnp.asarray(act[7] > 0.5)))

                def grab(_, d=d):
                    steps[0] += 1
                    if steps[0] % every == 0:
                        renderer.update_scene(d, cam)
                        frames.append(renderer.render().copy())
                        captions.append(caption)

                reference.step(m, d, act, env.config.substeps, after=grab)
                state = ctrl(state, jnp.asarray(act))
                drift = max(drift, float(np.abs(d.qpos - np.asarray(state.data.qpos)).max()))
            gap = float(goals.gaps(core.object_pos(env.physics, state.data)[: core.N_OBJECTS, :2])[a, b])
            ok = gap < goals.NEAR and int(state.held) < 0
            print(f"{caption}: gap {gap * 100:.1f} cm, {'near' if ok else 'not near'}", flush=True)
            tail = len(captions[-HOLD_FRAMES:])
            captions[-tail:] = [f"{caption}: gap {gap * 100:.1f} cm"] * tail
    finally:
        renderer.close()
    return frames, captions, drift


def record_episode(env: manip.Env, state, skill_ids, size: tuple[int, int], every: int, view: str = "front",
                   title: str = ""):
    """Frames and captions of a given skill sequence from a given (single) state, run on C MuJoCo
    (`CSkillStep`, the CPU skill step MPC used), one frame every `every` physics steps. Skills that do
    not run (-1, absent objects, a relation that already holds) add no frames."""
    from envs.manip.cskill import CSkillStep

    step = CSkillStep(env, threads=1)
    renderer = mujoco.Renderer(env.model, height=size[1], width=size[0])
    cam = camera(view)
    frames, captions, count = [], [], [0]
    scratch = mujoco.MjData(env.model)
    batch = jax.tree.map(lambda x: jnp.asarray(x)[None], state)
    try:
        for n, skill in enumerate(int(k) for k in skill_ids):
            if skill < 0:
                continue
            caption = f"{title}{n + 1}/{len(skill_ids)} {manip.skill_name(skill)}"

            poses = []

            def grab(m, d):  # on the step's worker thread: keep the pose, render on this thread (GL context)
                count[0] += 1
                if count[0] % every == 0:
                    poses.append(d.qpos.copy())

            batch, info = step(batch, jnp.asarray([skill], jnp.int32), after=grab)
            for q in poses:
                scratch.qpos[:] = q
                mujoco.mj_kinematics(env.model, scratch)
                renderer.update_scene(scratch, cam)
                frames.append(renderer.render().copy())
                captions.append(caption)
            tail = len(captions[-HOLD_FRAMES:])
            ok = "done" if bool(info.success[0]) else "failed"
            captions[-tail:] = [f"{caption}: {ok}"] * tail
        if frames:  # hold the final scene
            frames += [frames[-1]] * (2 * HOLD_FRAMES)
            captions += [f"{title}end"] * (2 * HOLD_FRAMES)
    finally:
        renderer.close()
    return frames, captions


def write_gif(path: str, frames: list, captions: list, frame_ms: int) -> None:
    """Captioned frames as a looping GIF."""
    images = []
    for f, c in zip(frames, captions, strict=True):
        im = Image.fromarray(f)
        ImageDraw.Draw(im).text((4, 4), c, fill=(255, 255, 255))
        images.append(im.convert("P", palette=Image.ADAPTIVE, colors=128))
    images[0].save(path, save_all=True, append_images=images[1:], duration=frame_ms, loop=0, optimize=True)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="Tabletop-O5")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--skills", type=int, default=3)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--every", type=int, default=5, help="physics steps (10 ms) per frame")
    p.add_argument("--view", choices=("front", "overhead"), default="front")
    p.add_argument("--out", default="docs/manip_skills.gif")
    a = p.parse_args()
    if a.every < 1 or a.skills < 1:
        p.error("--every and --skills must be >= 1")
    env = manip.make(a.task)
    frames, captions, drift = record(env, jax.random.PRNGKey(a.seed), a.skills, (a.width, a.height), a.every, a.view)
    print(f"largest C replay vs MJX qpos difference at a control step's end: {drift:.2e}")
    write_gif(a.out, frames, captions, frame_ms=round(a.every * float(env.model.opt.timestep) * 1000))
    print(f"wrote {a.out}: {len(frames)} frames, {os.path.getsize(a.out) / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
