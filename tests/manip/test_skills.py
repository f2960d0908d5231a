"""MoveANearB executions on a small fixed-seed batch, the no-op and already-held rules, the skill values
against their closed form, determinism, the camera, gym."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.manip as manip
from envs.manip import arm, core, goals, scene, skills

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
    # a skill whose relation did not hold at the start moved A in 14 control steps; one whose relation
    # held (this seed's random scenes have one) took 0 steps and left the scene as it was
    xy0 = np.asarray(jax.vmap(lambda s: core.object_pos(env.physics, s.data))(start))[:, :10, :2]
    already, steps = np.asarray(info.already), np.asarray(info.steps)
    assert 0 < already.sum() < BATCH and (steps == np.where(already, 0, skills.CONTROL_STEPS)).all()
    moved = np.linalg.norm(xy[np.arange(BATCH), a] - xy0[np.arange(BATCH), a], axis=-1)
    assert (moved[~already] > 0.01).all() and (moved[already] == 0).all()


@pytest.fixture(scope="module")
def step(env):
    return jax.jit(env.step)


def _at(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def test_values_of_moves_equal_the_closed_form_where_the_move_succeeds(env, batch):
    start, skill, _, info = batch
    closed = np.asarray(jax.vmap(lambda s: skills.closed_form_values(env.physics, s))(start))
    idx = np.arange(BATCH), np.asarray(skill)
    v = np.asarray(skills.value(info))
    ok = np.asarray(info.success)
    # the closed form is 1 where the relation held at the start, gamma ** 14 elsewhere; the executed value
    # agrees exactly where the skill succeeded, and is 0 where a move failed (the closed form's only error)
    already = np.asarray(info.already)
    np.testing.assert_allclose(closed[idx], np.where(already, 1.0, skills.GAMMA ** 14), rtol=1e-6)
    np.testing.assert_allclose(v[ok], closed[idx][ok], rtol=1e-6)
    assert (v[~ok] == 0).all() and ok[already].all()
    # every skill of a present pair is worth gamma ** 14 or 1, of an absent one 0
    a, b = (np.asarray(x) for x in skills.skill_objects(jnp.arange(skills.N_SKILLS)))
    present = np.asarray(start.present)
    both = present[:, a] & present[:, b]
    assert (closed[~both] == 0).all() and np.isin(closed[both], [1.0, np.float32(skills.GAMMA) ** 14]).all()


def test_a_held_relation_ends_at_once_as_a_success(env, batch, step):
    _, skill, end, info = batch
    i = int(np.nonzero(np.asarray(info.success))[0][0])
    s, k = _at(end, i), jnp.int32(skill[i])
    assert bool(skills.relation_holds(env.physics, s)[k])
    assert float(skills.closed_form_values(env.physics, s)[k]) == 1.0
    again, info2 = step(s, k)
    assert bool(info2.success) and bool(info2.already) and int(info2.steps) == 0
    assert skills.FAILURES[int(info2.failure)] == "none" and float(skills.value(info2)) == 1.0
    for x, y in zip(jax.tree.leaves(s), jax.tree.leaves(again), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # the same scene with A in the cup: the relation does not hold (the skill must still place A)
    a = int(skills.skill_objects(k)[0])
    gripping = s.replace(held=jnp.int32(a))
    assert not bool(skills.relation_holds(env.physics, gripping)[k])
    assert float(skills.closed_form_values(env.physics, gripping)[k]) == pytest.approx(skills.GAMMA ** 14)


def test_values_read_off_the_state_vector_equal_the_closed_form(env, batch):
    """`env.vector_values` (the exact-values ablation's Z) from `Obs.vector`, against `closed_form_values`
    of the state, on the batch's start and end scenes and with an object in the cup."""
    from envs.manip.env import vector_values

    start, skill, end, _ = batch
    a = skills.skill_objects(skill)[0]
    gripping = end.replace(held=jnp.where(jnp.arange(BATCH) % 2 == 0, a, -1).astype(jnp.int32))
    for states in (start, end, gripping):
        vec = jax.vmap(lambda s: env.observe(s).vector())(states)
        ours = np.asarray(vector_values(vec))
        want = np.asarray(jax.vmap(lambda s: skills.closed_form_values(env.physics, s))(states))
        np.testing.assert_array_equal(ours, want)
        assert (want == 1.0).any() or states is start
    two = np.asarray(vector_values(vec.reshape(2, BATCH // 2, -1)))  # leading dims
    np.testing.assert_array_equal(two.reshape(BATCH, -1), ours)


def test_same_seed_same_result(run_batch, batch):
    again = run_batch(jax.random.split(jax.random.PRNGKey(7), BATCH))
    for x, y in zip(jax.tree.leaves(batch), jax.tree.leaves(again), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_skill_with_an_absent_object_is_a_no_op(env, batch, step):
    start = jax.tree.map(lambda x: x[0], batch[0])
    absent = int(np.nonzero(~np.asarray(start.present))[0][0])
    present = int(np.nonzero(np.asarray(start.present))[0][0])
    end, info = step(start, jnp.int32(manip.skill_index(absent, present)))
    assert not bool(info.valid) and not bool(info.success) and skills.FAILURES[int(info.failure)] == "invalid"
    assert int(info.steps) == 0 and float(skills.value(info)) == 0.0
    assert float(skills.closed_form_values(env.physics, start)[manip.skill_index(absent, present)]) == 0.0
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
    # the camera does not draw the arm (its links, cup and pedestal are in scene.ROBOT_GROUP), which waits above
    # the workspace after a skill: nothing is nearer than the tallest object's top, and every object is seen
    assert (m.geom_group == scene.ROBOT_GROUP).sum() == len(arm.LINKS) + 2
    present = np.nonzero(np.asarray(state.present))[0]
    assert depth.min() >= cam.pos[2] - top[present].max() - 0.01
    for i in present:
        h = cam.pos[2] - top[i]
        u = int(round((-(pos[i, 1] - cam.pos[1]) / (h * half) + 1) / 2 * 63))  # image right = world -y
        v = int(round((1 - (pos[i, 0] - cam.pos[0]) / (h * half)) / 2 * 63))  # image up = world +x
        px = rgb[v, u] / 255.0
        scale = px @ colours[i] / max(colours[i] @ colours[i], 1e-6)  # shading only scales the colour
        assert np.abs(px - scale * colours[i]).max() < 0.08, (manip.OBJECTS[i].name, px, colours[i])
        assert depth[v, u] == pytest.approx(h, abs=0.01)


def test_gym_env_steps_one_skill():
    env = gymnasium.make("VFS/Tabletop-O5-v0")
    assert env.unwrapped.backend == "c"  # C MuJoCo on a CPU host (its agreement with MJX: below)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and "~" in info["goal"]
    present = obs["state"][30:40] > 0.5
    a, b = np.nonzero(present)[0][:2]
    obs, reward, terminated, truncated, info = env.step(manip.skill_index(int(a), int(b)))
    assert env.observation_space.contains(obs) and reward in (0.0, 1.0) and not truncated
    assert info["failure"] in skills.FAILURES and info["control_steps"] in (0, 14)
    expected = skills.GAMMA ** info["control_steps"] if info["skill_success"] else 0.0
    assert info["skill_value"] == pytest.approx(expected)
    with pytest.raises(ValueError, match="action must be an int"):
        env.step(90)
    with pytest.raises(ValueError, match="backend must be one of"):
        gymnasium.make("VFS/Tabletop-O5-v0", backend="warp")


@pytest.mark.slow
def test_gym_env_backends_agree():
    """The accelerator's backend (one jitted MJX skill; slow here: it compiles the whole skill) against C."""
    out = {}
    for backend in ("c", "mjx"):
        env = gymnasium.make("VFS/Tabletop-O5-v0", backend=backend)
        obs, _ = env.reset(seed=1)
        a, b = np.nonzero(obs["state"][30:40] > 0.5)[0][:2]
        out[backend] = env.step(manip.skill_index(int(a), int(b)))
    (oc, rc, tc, _, ic), (om, rm, tm, _, im) = out["c"], out["mjx"]
    assert ic == im and rc == rm and tc == tm
    np.testing.assert_allclose(oc["state"][:50], om["state"][:50], atol=5e-3)  # objects, presence, cup
    np.testing.assert_allclose(oc["state"][50:], om["state"][50:], atol=0.03)  # the arm back home: float32 drift


@pytest.mark.slow
@pytest.mark.parametrize("task", ["Tabletop-O5", "Tabletop-O10"])
def test_skill_success_over_1000_executions(task):
    from experiments.manip_skills import run

    r = run(task, 1000, 250, log=lambda _: None)
    assert r["success"] >= 0.90, r["failures"]


def test_c_mujoco_skill_step_agrees_with_mjx(env, batch):
    """The CPU path (`cskill.CSkillStep`: JAX plan, C MuJoCo physics) against MJX on the same scenes: the
    same outcome, cup and steps, and object positions within 5 mm (float64 C against float32 MJX)."""
    from envs.manip.cskill import CSkillStep

    start, skill, end, info = batch
    c_end, c_info = CSkillStep(env, threads=2)(start, skill)
    for f in ("valid", "success", "failure", "already", "steps", "gripped"):
        np.testing.assert_array_equal(np.asarray(getattr(c_info, f)), np.asarray(getattr(info, f)), err_msg=f)
    np.testing.assert_array_equal(np.asarray(c_end.held), np.asarray(end.held))
    np.testing.assert_array_equal(np.asarray(c_end.steps), np.asarray(end.steps))
    pos = lambda s: np.asarray(jax.vmap(lambda x: core.object_pos(env.physics, x.data))(s))[:, :10]
    np.testing.assert_allclose(pos(c_end), pos(end), atol=5e-3)
    # the returned state is a full State: kinematics are consistent with qpos (the camera reads them)
    np.testing.assert_allclose(np.asarray(c_info.gap), np.asarray(info.gap), atol=5e-3)
