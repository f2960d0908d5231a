"""MoveANearB executions on a small fixed-seed batch, the no-op rule, determinism, the camera, gym."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.manip as manip
from envs.manip import core, goals, skills

BATCH = 6
pytestmark = pytest.mark.xdist_group("manip_skills")  # one worker compiles the shared batch


@pytest.fixture(scope="module")
def env():
    return manip.make("Tabletop-O5")


@pytest.fixture(scope="module")
def run_batch(env):
    return jax.jit(jax.vmap(env.random_execution))


@pytest.fixture(scope="module")
def batch(run_batch):
    return run_batch(jax.random.split(jax.random.PRNGKey(7), BATCH))


def test_skills_succeed_on_a_fixed_seed_batch(env, batch):
    start, skill, end, info = batch
    a, b = (np.asarray(x) for x in skills.skill_objects(skill))
    assert np.asarray(info.valid).all()
    assert np.asarray(info.success).mean() >= 5 / 6, np.asarray(info.failure)
    xy = np.asarray(jax.vmap(lambda s: core.object_pos(env.physics, s.data))(end))[:, :10, :2]
    for i in np.nonzero(np.asarray(info.success))[0]:
        gap = np.linalg.norm(xy[i, a[i]] - xy[i, b[i]]) - goals.RADII[a[i]] - goals.RADII[b[i]]
        assert gap < goals.NEAR and abs(gap - float(info.gap[i])) < 1e-5
        assert int(end.held[i]) == -1
        assert bool(np.asarray(env.near(jax.tree.map(lambda x: x[i], end)))[a[i], b[i]])
    # the skill moved A (it did not just find A near B already)
    xy0 = np.asarray(jax.vmap(lambda s: core.object_pos(env.physics, s.data))(start))[:, :10, :2]
    assert (np.linalg.norm(xy[np.arange(BATCH), a] - xy0[np.arange(BATCH), a], axis=-1) > 0.01).all()


def test_same_seed_same_result(run_batch, batch):
    again = run_batch(jax.random.split(jax.random.PRNGKey(7), BATCH))
    for x, y in zip(jax.tree.leaves(batch), jax.tree.leaves(again), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_skill_with_an_absent_object_is_a_no_op(env, batch):
    start = jax.tree.map(lambda x: x[0], batch[0])
    absent = int(np.nonzero(~np.asarray(start.present))[0][0])
    present = int(np.nonzero(np.asarray(start.present))[0][0])
    end, info = jax.jit(env.step)(start, jnp.int32(manip.skill_index(absent, present)))
    assert not bool(info.valid) and not bool(info.success) and skills.FAILURES[int(info.failure)] == "invalid"
    for x, y in zip(jax.tree.leaves(start), jax.tree.leaves(end), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_camera_sees_each_object_in_its_colour(env, batch):
    state = jax.tree.map(lambda x: x[1], batch[2])  # after a skill: the arm is back home
    rgb, depth = jax.jit(env.render)(state)
    rgb, depth = np.asarray(rgb), np.asarray(depth)
    assert rgb.shape == (64, 64, 3) and rgb.dtype == np.uint8 and (depth > 0).all()
    m = env.model
    cam = m.cam("overhead")
    pos = np.asarray(core.object_pos(env.physics, state.data))[:10]
    top = np.asarray(core.top_z(env.physics, state.data))[:10]
    half = np.tan(np.deg2rad(cam.fovy[0]) / 2)
    colours = np.array([o.rgba[:3] for o in manip.OBJECTS])
    seen = 0
    for i in np.nonzero(np.asarray(state.present))[0]:
        h = cam.pos[2] - top[i]
        u = int(round((-(pos[i, 1] - cam.pos[1]) / (h * half) + 1) / 2 * 63))  # image right = world -y
        v = int(round((1 - (pos[i, 0] - cam.pos[0]) / (h * half)) / 2 * 63))  # image up = world +x
        if depth[v, u] < h - 0.02:  # the arm is in front of this object
            continue
        seen += 1
        px = rgb[v, u] / 255.0
        scale = px @ colours[i] / max(colours[i] @ colours[i], 1e-6)  # shading only scales the colour
        assert np.abs(px - scale * colours[i]).max() < 0.08, (manip.OBJECTS[i].name, px, colours[i])
        assert depth[v, u] == pytest.approx(h, abs=0.01)
    assert seen >= 3


def test_gym_env_steps_one_skill():
    env = gymnasium.make("VFS/Tabletop-O5-v0")
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and "~" in info["goal"]
    present = obs["state"][30:40] > 0.5
    a, b = np.nonzero(present)[0][:2]
    obs, reward, terminated, truncated, info = env.step(manip.skill_index(int(a), int(b)))
    assert env.observation_space.contains(obs) and reward in (0.0, 1.0) and not truncated
    assert info["failure"] in skills.FAILURES
    with pytest.raises(ValueError, match="action must be an int"):
        env.step(90)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["Tabletop-O5", "Tabletop-O10"])
def test_skill_success_over_1000_executions(task):
    from experiments.manip_skills import run

    r = run(task, 1000, 250, log=lambda _: None)
    assert r["success"] >= 0.90, r["failures"]
