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
