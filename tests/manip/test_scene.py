"""The scene loads and steps in MJX and C MuJoCo alike; kinematics and names are what they claim."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import envs.manip as manip
from envs.manip import arm, core, layout, reference, scene, skills


@pytest.fixture(scope="module")
def env():
    return manip.make("Tabletop-O5")


def test_model_counts(env):
    m = env.model
    assert m.nu == 7 and m.neq == 10 and m.nq == 7 + 7 * 10
    assert len(manip.OBJECTS) == 10 and len({(o.shape, o.size) for o in manip.OBJECTS}) == 10
    assert len({o.rgba for o in manip.OBJECTS}) == 10
    assert manip.make("Tabletop-O5", scene=manip.SceneConfig(n_distractors=2)).physics.n_distractors == 2


def test_fk_matches_mujoco_kinematics(env):
    m = env.model
    d = mujoco.MjData(m)
    fk = jax.jit(arm.fk)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(arm.JOINT_RANGE[:, 0], arm.JOINT_RANGE[:, 1]).astype(np.float32)
        d.qpos[:7] = q
        mujoco.mj_kinematics(m, d)
        pos, rot = fk(jnp.asarray(q))
        np.testing.assert_allclose(np.asarray(pos), d.site_xpos[env.physics.tcp_site], atol=1e-5)
        np.testing.assert_allclose(np.asarray(rot), d.site_xmat[env.physics.tcp_site].reshape(3, 3), atol=1e-5)


def test_ik_reaches_the_workspace_pointing_down():
    ik = jax.jit(arm.ik)
    q = jnp.asarray(arm.HOME)
    for target in [(0.28, -0.34, 0.01), (0.74, 0.34, 0.01), (0.74, -0.34, 0.40), (0.28, 0.0, 0.40), (0.74, 0.34, 0.40)]:
        q = ik(jnp.asarray(target), q)
        pos, rot = arm.fk(q)
        assert np.linalg.norm(np.asarray(pos) - target) < 0.006
        assert float(rot[2, 2]) < -0.999


def test_names_and_configs_fail_clearly():
    with pytest.raises(ValueError, match="unknown manipulation task 'Tabletop-O7'.*Tabletop-O5"):
        manip.make("Tabletop-O7")
    with pytest.raises(ValueError, match="unknown object 'spoon'.*bowl"):
        manip.object_index("spoon")
    with pytest.raises(ValueError, match="unknown object 'spoon'"):
        manip.skill_index("spoon", "bowl")
    with pytest.raises(ValueError, match="two different objects"):
        manip.skill_index("cup", "cup")
    with pytest.raises(ValueError, match="n_on_table must be an int in 2..10"):
        manip.make("Tabletop-O5", n_on_table=11)
    with pytest.raises(ValueError, match="unknown EnvConfig field"):
        manip.make("Tabletop-O5", objects=3)
    with pytest.raises(ValueError, match="n_distractors must be an int in 0..5"):
        manip.SceneConfig(n_distractors=9)


def test_skill_ids_round_trip():
    ids = [manip.skill_index(a, b) for a in range(10) for b in range(10) if a != b]
    assert sorted(ids) == list(range(90))
    a, b = manip.skill_objects(jnp.asarray(ids))
    pairs = [(a_, b_) for a_ in range(10) for b_ in range(10) if a_ != b_]
    assert list(zip(np.asarray(a).tolist(), np.asarray(b).tolist(), strict=False)) == pairs
    assert manip.skill_name(manip.skill_index("apple", "bowl")) == "MoveANearB(apple, bowl)"


def test_reset_layouts_are_valid():
    env = manip.make("Tabletop-O10", scene=manip.SceneConfig(n_distractors=3))
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 64))
    pos = np.asarray(jax.vmap(lambda s: core.object_pos(env.physics, s.data))(states))
    rad = layout.radii(3)
    (x0, x1), (y0, y1) = scene.WORKSPACE
    assert np.asarray(states.present).all()
    for p in pos:
        gap = np.linalg.norm(p[:, None, :2] - p[None, :, :2], axis=-1) - rad[:, None] - rad[None]
        np.fill_diagonal(gap, np.inf)
        assert gap.min() >= layout.MIN_GAP - 1e-6
        assert (p[:, 0] - rad >= x0 - 1e-6).all() and (p[:, 0] + rad <= x1 + 1e-6).all()
        assert (p[:, 1] - rad >= y0 - 1e-6).all() and (p[:, 1] + rad <= y1 + 1e-6).all()
    o5 = jax.jit(jax.vmap(manip.make("Tabletop-O5").reset))(jax.random.split(jax.random.PRNGKey(1), 200))
    present = np.asarray(o5.present)
    assert (present.sum(1) == 5).all() and (present.mean(0) > 0.35).all() and (present.mean(0) < 0.65).all()


def test_reset_positions_are_c_mujocos(env):
    """A fresh state carries what `mj_forward` computes for the positions the skills, the camera and the
    state vector read (`layout.positions`: kinematics, com and camera, not the dynamics)."""
    state = jax.jit(env.reset)(jax.random.PRNGKey(5))
    _, d = reference.to_mujoco(env.physics, state)
    for f in ("xpos", "xquat", "xmat", "geom_xpos", "geom_xmat", "site_xpos", "cam_xpos", "cam_xmat", "subtree_com"):
        ours, theirs = np.asarray(getattr(state.data, f)), getattr(d, f)
        np.testing.assert_allclose(ours.reshape(theirs.shape), theirs, atol=1e-5, err_msg=f)
    assert np.abs(d.cam_xpos).max() > 0.1  # the camera is placed, not left at the origin


def test_mjx_trajectory_matches_c_mujoco(env):
    """Same model, same start, same joint targets: MJX (float32) follows C MuJoCo within tolerance."""
    state = jax.jit(env.reset)(jax.random.PRNGKey(3))
    a, b = jnp.int32(0), jnp.int32(1)
    way, _ = skills.plan(env.physics, state, a, b)
    targets = np.asarray(jax.jit(skills.joint_targets)(way, state.data.qpos[:7]))[:4]
    m, d = reference.to_mujoco(env.physics, state)
    step = jax.jit(env.step_control)
    for q in targets:
        action = np.concatenate([q, [0.0]]).astype(np.float32)
        state = step(state, jnp.asarray(action))
        reference.step(m, d, action, env.config.substeps)
        np.testing.assert_allclose(np.asarray(state.data.qpos[:7]), d.qpos[:7], atol=2e-3)
        np.testing.assert_allclose(np.asarray(state.data.qpos[7:]), d.qpos[7:], atol=2e-3)
        np.testing.assert_allclose(np.asarray(core.tcp_pos(env.physics, state.data)),
                                   d.site_xpos[env.physics.tcp_site], atol=2e-3)


def test_distractor_options_change_the_scene():
    red = manip.make("Tabletop-O5", scene=manip.SceneConfig(table_rgba=(1.0, 0.0, 0.0, 1.0), n_distractors=1))
    np.testing.assert_allclose(red.model.geom("table").rgba, [1, 0, 0, 1])
    s = jax.jit(red.reset)(jax.random.PRNGKey(0))
    d_xy = np.asarray(core.object_pos(red.physics, s.data))[10, :2]
    (x0, x1), (y0, y1) = scene.WORKSPACE
    assert x0 <= d_xy[0] <= x1 and y0 <= d_xy[1] <= y1  # the distractor is on the table
    noisy = manip.make("Tabletop-O5", arm_noise=0.3)
    q = np.asarray(jax.jit(noisy.reset)(jax.random.PRNGKey(0)).data.qpos[:7])
    assert 0.01 < np.abs(q - arm.HOME).max() <= 0.3 + 1e-6
