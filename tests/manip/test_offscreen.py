"""The offscreen GIF tool: C MuJoCo frames of MJX skill executions (skipped where no GL context opens)."""

import jax
import mujoco
import numpy as np
import pytest

import envs.manip as manip
from envs.manip import reference
from experiments import gif_manip


def _gl_ok(model) -> bool:
    try:
        mujoco.Renderer(model, 16, 16).close()
        return True
    except Exception:  # no EGL/OSMesa/GLFW on this machine
        return False


def test_reference_step_calls_after_each_physics_step():
    env = manip.make("Tabletop-O5")
    m, d = reference.to_mujoco(env.physics, jax.jit(env.reset)(jax.random.PRNGKey(0)))
    seen = []
    reference.step(m, d, np.concatenate([d.qpos[:7], [0.0]]), env.config.substeps, after=seen.append)
    assert seen == list(range(env.config.substeps))


def test_gif_frames_follow_the_mjx_execution(tmp_path):
    env = manip.make("Tabletop-O5")
    if not _gl_ok(env.model):
        pytest.skip("no OpenGL context for mujoco.Renderer (MUJOCO_GL)")
    frames, captions, drift = gif_manip.record(env, jax.random.PRNGKey(0), 1, (64, 48), every=20, view="front")
    assert len(frames) == len(captions) == manip.skills.CONTROL_STEPS  # one frame per control step
    assert frames[0].shape == (48, 64, 3) and frames[0].dtype == np.uint8
    assert np.abs(frames[0].astype(int) - frames[6].astype(int)).max() > 50  # the arm moved in view
    assert drift < 5e-3  # the C replay of each control step ends where MJX does
    assert captions[0].startswith("1/1 MoveANearB(") and "gap" in captions[-1]
    path = tmp_path / "a.gif"
    gif_manip.write_gif(str(path), frames, captions, frame_ms=200)
    assert path.stat().st_size > 1000


def test_record_episode_renders_the_c_skill_step():
    env = manip.make("Tabletop-O5")
    if not _gl_ok(env.model):
        pytest.skip("no OpenGL context for mujoco.Renderer (MUJOCO_GL)")
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    skill = int(manip.skills.random_valid_skill(jax.random.PRNGKey(1), state.present))
    frames, captions = gif_manip.record_episode(env, state, [-1, skill], (64, 48), every=20)
    steps = manip.skills.CONTROL_STEPS * env.config.substeps // 20
    assert len(frames) == len(captions) == steps + 2 * gif_manip.HOLD_FRAMES  # the no-op adds no frames
    assert captions[0].startswith("2/2 MoveANearB(") and captions[steps - 1].endswith(("done", "failed"))
    assert np.abs(frames[0].astype(int) - frames[steps - 1].astype(int)).max() > 50
