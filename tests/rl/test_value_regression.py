"""Table-top critic regression: targets from zero-step outcomes, fitting a fixed dataset, the NaN guard."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vfs_jax.repr.image_critics import CameraObs, ImageCritics, StateCritics
from vfs_jax.rl.value_regression import Dataset, FitConfig, ValueFit, predict, targets


def test_targets_hand_case():
    g14 = 0.98 ** 14
    closed = np.array([[1.0, g14, 0.0, g14], [0.0, g14, g14, 1.0]], np.float32)
    skill = np.array([1, 3])
    value = np.array([g14, 1.0], np.float32)  # row 1 executed a held skill
    t, m = targets(closed, skill, value)
    known = m > 0
    np.testing.assert_array_equal(known, [[True, True, True, False], [True, False, False, True]])
    np.testing.assert_allclose(t[known], [1.0, g14, 0.0, 0.0, 1.0], rtol=1e-6)
    # three cases weigh the same: absent (2 entries), held and not executed (1), executed (2); 5 in all
    np.testing.assert_allclose(m[known], [5 / 3, 5 / 6, 5 / 6, 5 / 6, 5 / 6], rtol=1e-6)


def _state_data(n=64, d=53, k=90, seed=0):
    r = np.random.default_rng(seed)
    x = r.normal(size=(n, d)).astype(np.float32)
    # a learnable rule: output j is 1, 0.754 or 0 by the sign pattern of two inputs
    a, b = x[:, :k % d + 1][:, :1], x[:, 1:2]
    closed = np.where(a > 0.5, 1.0, np.where(b > 0, 0.98 ** 14, 0.0)) * np.ones((1, k), np.float32)
    skill = r.integers(0, k, n)
    value = closed[np.arange(n), skill]
    t, m = targets(closed.astype(np.float32), skill, value)
    return Dataset(jnp.asarray(x), jnp.asarray(t), jnp.asarray(m)), t, m


def test_state_critics_fit_a_small_fixed_dataset():
    data, t, m = _state_data()
    fit = ValueFit(FitConfig(batch=32, updates_per_chunk=100, lr=3e-3), StateCritics(hidden=(64,), head="mlp"))
    fs = jax.jit(fit.init)(jax.random.PRNGKey(0))
    chunk = jax.jit(fit.chunk)
    fs, m0 = chunk(fs, data)
    for _ in range(5):
        fs, ms = chunk(fs, data)
    assert float(ms["loss"]) < 0.5 * float(m0["loss"])
    v = predict(fit.critics, fs.params, data.obs, batch=16)
    assert np.abs(v - t)[m > 0].mean() < 0.05 and int(ms["nan_step"]) == -1


def test_image_critics_shapes_and_range():
    critics = ImageCritics(channels=(4, 8), hidden=16)
    params = critics.init(jax.random.PRNGKey(1))
    obs = CameraObs(jnp.zeros((2, 3, 64, 64, 3), jnp.uint8), jnp.full((2, 3, 64, 64), 900, jnp.uint16))
    v = critics(params, obs)
    chex.assert_shape(v, (2, 3, 90))
    assert bool(((v >= 0) & (v <= 1)).all())


def test_gated_values_are_zero_exactly_where_the_presence_head_reads_a_or_b_absent():
    from envs.manip import skills as mskills
    from experiments import manip_methods

    critics = ImageCritics(channels=(4, 8, 8), hidden=16)
    params = critics.init(jax.random.PRNGKey(3))
    rng = np.random.default_rng(0)
    obs = CameraObs(jnp.asarray(rng.integers(0, 255, (6, 64, 64, 3)), jnp.uint8),
                    jnp.asarray(rng.integers(500, 1500, (6, 64, 64)), jnp.uint16))
    bias = params["params"]["present"]["bias"]  # shift presence so that both signs occur across objects
    params["params"]["present"]["bias"] = bias - jnp.median(critics._apply(params, obs)[2])
    _, _, present = critics._apply(params, obs)
    on = np.asarray(present) > 0
    assert on.any() and (~on).any()
    a, b = (np.asarray(x) for x in mskills.skill_objects(jnp.arange(90)))  # the skills' own (A, B) order
    want = np.asarray(critics(params, obs)) * (on[:, a] & on[:, b])
    got = np.asarray(critics.gated(params, obs))
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=0)
    assert (got[~(on[:, a] & on[:, b])] == 0).all()
    method = manip_methods.make("VFS gated", critics, params)  # the ablation reads these values
    np.testing.assert_allclose(np.asarray(method.features(obs.rgb, obs.depth, None)), got, rtol=1e-5, atol=1e-7)


def test_a_nan_target_is_reported_and_not_trained_on():
    data, _, _ = _state_data(n=16)
    data = data.replace(target=data.target.at[:].set(jnp.nan))
    fit = ValueFit(FitConfig(batch=8, updates_per_chunk=3), StateCritics(hidden=(8,)))
    fs = fit.init(jax.random.PRNGKey(0))
    out, ms = jax.jit(fit.chunk)(fs, data)
    assert int(ms["nan_step"]) == 0
    chex.assert_trees_all_close(out.params, fs.params)


def test_decayed_step_size_stops_the_params_after_decay_steps_and_a_bad_value_is_refused():
    data, _, _ = _state_data(n=16)
    fit = ValueFit(FitConfig(batch=8, updates_per_chunk=5, decay_steps=5), StateCritics(hidden=(8,)))
    fs = jax.jit(fit.init)(jax.random.PRNGKey(0))
    chunk = jax.jit(fit.chunk)
    moved, _ = chunk(fs, data)  # the first 5 updates move the params (lr 1e-3 -> 0 along a cosine)
    assert not np.allclose(jax.tree.leaves(moved.params)[0], jax.tree.leaves(fs.params)[0])
    after, _ = chunk(moved, data)  # past decay_steps the step size is zero
    chex.assert_trees_all_close(after.params, moved.params)
    with pytest.raises(ValueError, match="decay_steps"):
        FitConfig(decay_steps=-1)


def test_keypoint_supervision_is_a_finite_scalar_and_lowest_at_the_truth():
    from vfs_jax.repr.image_critics import cell_centres

    np.testing.assert_allclose(np.asarray(cell_centres(4, 4))[[0, -1]], [[-1, -1], [1, 1]], atol=1e-6)
    critics = ImageCritics(image_size=16, channels=(4, 4), hidden=8)
    params = critics.init(jax.random.PRNGKey(0))
    obs = CameraObs(jnp.zeros((2, 16, 16, 3), jnp.uint8), jnp.full((2, 16, 16), 900, jnp.uint16))
    where = jnp.zeros((2, 10, 3)).at[:, :, 2].set(1.0)
    loss = critics.supervision(params, obs, where)
    assert loss.shape == () and bool(jnp.isfinite(loss))
    fit = ValueFit(FitConfig(batch=2, updates_per_chunk=30, lr=1e-2, aux_weight=1.0), critics)
    target = jnp.zeros((2, 90))
    fs, _ = jax.jit(fit.chunk)(fit.init(jax.random.PRNGKey(0)), Dataset(obs, target, jnp.ones((2, 90)), where))
    assert float(critics.supervision(fs.params, obs, where)) < float(loss)
    dense = ImageCritics(image_size=16, channels=(4,), hidden=8, head="dense")
    try:
        dense.supervision(dense.init(jax.random.PRNGKey(0)), obs, where)
    except ValueError as e:
        assert "keypoints" in str(e)
    else:
        raise AssertionError("the dense head accepted keypoint supervision")


def test_pair_head_reads_absolute_positions_only_when_asked():
    """Translating every keypoint together keeps the offsets: the relative pair head gives the same values, the
    `absolute` one (for the camera's perspective) does not; `keypoints` reads the head's own attention."""
    from vfs_jax.repr.image_critics import _Pairs

    pos = jax.random.uniform(jax.random.PRNGKey(0), (10, 2))
    feats = jax.random.normal(jax.random.PRNGKey(1), (10, 1))
    for absolute, same in ((False, True), (True, False)):
        head = _Pairs(8, 10, absolute)
        params = head.init(jax.random.PRNGKey(2), pos, feats)
        a, b = head.apply(params, pos, feats), head.apply(params, pos + 0.3, feats)
        chex.assert_shape(a, (90,))
        assert bool(jnp.allclose(a, b, atol=1e-6)) == same
    critics = ImageCritics(image_size=16, channels=(4, 4), hidden=8, absolute=True)
    params = critics.init(jax.random.PRNGKey(0))
    obs = CameraObs(jnp.asarray(np.random.default_rng(0).integers(0, 255, (2, 16, 16, 3)), jnp.uint8),
                    jnp.full((2, 16, 16), 900, jnp.uint16))
    pos, logit = critics.keypoints(params, obs)
    chex.assert_shape((pos, logit), ((2, 10, 2), (2, 10)))
    assert bool((jnp.abs(pos) <= 1).all())
    np.testing.assert_allclose(np.asarray(logit), np.asarray(critics._apply(params, obs)[2]), rtol=1e-6)
