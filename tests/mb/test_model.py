"""One-step models: the loss drops on a small dataset, shapes, the residual form, config errors."""

import chex
import jax
import jax.numpy as jnp
import pytest

from vfs_jax.mb.model import ImageModel, ModelConfig, ModelFit, Transitions, VectorModel


def _toy(n=512, dim=6, skills=4, seed=0):
    """x' = x + 0.5 e_(o mod dim) for skills that 'move', x unchanged for the last skill."""
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
    x = jax.random.uniform(k1, (n, dim))
    o = jax.random.randint(k2, (n,), 0, skills)
    delta = jnp.where((o < skills - 1)[:, None], 0.5 * jax.nn.one_hot(o % dim, dim), 0.0)
    return Transitions(x, o, x + delta)


def test_vector_model_loss_drops():
    data = _toy()
    fit = ModelFit(ModelConfig(batch=64, updates_per_chunk=150, lr=1e-3), VectorModel(6, 4, hidden=(64, 64)))
    st = fit.init(jax.random.PRNGKey(0))
    before = fit.evaluate(st.params, data)["mse"]
    chunk = jax.jit(fit.chunk)
    for _ in range(2):
        st, m = chunk(st, data)
    after = fit.evaluate(st.params, data)
    assert int(m["nan_step"]) == -1 and int(m["updates"]) == 300
    assert after["mse"] < 0.1 * before and after["mse"] < 0.1 * after["mse_identity"]


def test_image_model_loss_drops_and_shapes():
    k = jax.random.PRNGKey(1)
    x = jax.random.uniform(k, (256, 8, 8, 2))
    o = jnp.arange(256) % 3
    data = Transitions(x, o, x.at[:, 0, 0, 0].add(jnp.where(o == 1, 1.0, 0.0)))
    model = ImageModel(size=8, channels_in=2, n_skills=3, channels=(8,), hidden=32)
    fit = ModelFit(ModelConfig(batch=32, updates_per_chunk=200, lr=3e-3), model)
    st = fit.init(jax.random.PRNGKey(0))
    chex.assert_shape(model(st.params, x[:5], o[:5]), (5, 8, 8, 2))
    chex.assert_shape(model(st.params, x[:6].reshape(2, 3, 8, 8, 2), o[:6].reshape(2, 3)), (2, 3, 8, 8, 2))
    before = fit.evaluate(st.params, data)["mse"]
    st, _ = jax.jit(fit.chunk)(st, data)
    assert fit.evaluate(st.params, data)["mse"] < 0.3 * before


def test_vector_model_is_residual_and_batched():
    model = VectorModel(3, 5, hidden=(8,))
    params = model.init(jax.random.PRNGKey(0))
    params = jax.tree.map(jnp.zeros_like, params)  # a zero MLP predicts "nothing changes"
    x = jnp.arange(12.0).reshape(2, 2, 3)
    chex.assert_trees_all_close(model(params, x, jnp.zeros((2, 2), jnp.int32)), x)


@pytest.mark.parametrize("kw, field", [({"batch": 0}, "batch"), ({"updates_per_chunk": 1.5}, "updates_per_chunk"),
                                       ({"lr": 0.0}, "lr")])
def test_config_errors_name_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        ModelConfig(**kw)


def test_same_seed_same_params():
    data = _toy(n=64)
    fit = ModelFit(ModelConfig(batch=16, updates_per_chunk=10), VectorModel(6, 4, hidden=(16,)))
    a = jax.jit(fit.chunk)(fit.init(jax.random.PRNGKey(3)), data)[0].params
    b = jax.jit(fit.chunk)(fit.init(jax.random.PRNGKey(3)), data)[0].params
    chex.assert_trees_all_equal(a, b)


def test_windows_rollout_and_the_unrolled_fit():
    """`windows` cuts every k-skill window of chained trajectories (a hand example); the rollout feeds the model its
    own predictions (equal to calling it k times); with k = 1 the rollout loss is the one-step loss; a fit on
    3-step windows of a toy chain drives its 3-step rollout error down."""
    from vfs_jax.mb.model import Windows, windows

    x = jnp.arange(8.0).reshape(2, 4, 1)  # two trajectories of 3 skills
    o = jnp.asarray([[10, 11, 12], [20, 21, 22]])
    w = windows(x, o, 2)
    chex.assert_trees_all_equal(w.x[:, :, 0], jnp.asarray([[0, 1, 2], [1, 2, 3], [4, 5, 6], [5, 6, 7]], jnp.float32))
    chex.assert_trees_all_equal(w.o, jnp.asarray([[10, 11], [11, 12], [20, 21], [21, 22]], jnp.int32))
    for bad in (0, 4, 2.0):
        with pytest.raises(ValueError, match="windows: k must be"):
            windows(x, o, bad)
    with pytest.raises(ValueError, match="windows: x must be"):
        windows(x[:, :3], o, 1)
    fit = ModelFit(ModelConfig(batch=64, updates_per_chunk=200, lr=1e-3, unroll=3), VectorModel(6, 4, hidden=(64, 64)))
    st = fit.init(jax.random.PRNGKey(0))
    k1, k2 = jax.random.split(jax.random.PRNGKey(3))
    ot = jax.random.randint(k1, (256, 5), 0, 4)
    steps = jnp.where((ot < 3)[..., None], 0.2 * jax.nn.one_hot(ot % 6, 6), 0.0)
    xt = jnp.concatenate([jnp.zeros((256, 1, 6)), jnp.cumsum(steps, 1)], 1) + jax.random.uniform(k2, (256, 1, 6))
    data = windows(xt, ot, 3)
    assert isinstance(data, Windows) and data.x.shape == (256 * 3, 4, 6)
    manual, xh = [], data.x[:, 0]
    for t in range(3):
        xh = fit.model(st.params, xh, data.o[:, t])
        manual.append(xh)
    chex.assert_trees_all_close(fit.rollout(st.params, data.x[:, 0], data.o), jnp.stack(manual), rtol=1e-6)
    one = windows(xt, ot, 1)
    chex.assert_trees_all_close(fit.rollout_loss(st.params, one.x, one.o),
                                fit.loss(st.params, one.x[:, 0], one.o[:, 0], one.x[:, 1]), rtol=1e-6)
    before = fit.evaluate_rollout(st.params, data)["rollout_mse"]
    chunk = jax.jit(fit.chunk)
    for _ in range(3):
        st, m = chunk(st, data)
    after = fit.evaluate_rollout(st.params, data)["rollout_mse"]
    assert int(m["nan_step"]) == -1 and len(after) == 3
    assert after[2] < 0.1 * before[2], (before, after)
    with pytest.raises(ValueError, match="unroll"):
        ModelConfig(unroll=0)
