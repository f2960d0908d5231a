"""The `embed(params, obs)` interface: parameters are a pytree argument, not part of the static embed."""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

import envs.maze as M
from vfs_jax.repr import OracleCritics, over_leading
from vfs_jax.vfs import skill_obs, vfs


@dataclass(frozen=True)
class LinearEmbed:
    """A toy learned representation: a linear map of the one-hot cell types."""

    dim: int = 3

    def init(self, key):
        return {"w": jax.random.normal(key, (11, self.dim))}

    def __call__(self, params, obs):
        one = lambda o: jax.nn.one_hot(o.image[..., 0], 11).sum((0, 1)) @ params["w"]
        return over_leading(one, obs, 3, lambda o: o.image)

    def aux_loss(self, params, batch, key):
        return jnp.sum(params["w"] ** 2)


def test_params_travel_as_a_pytree_without_retracing():
    env = M.make("MultiRoom-N2-S4")
    obs = skill_obs(jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4)))
    emb = LinearEmbed()
    traces = []

    @jax.jit
    def f(params, obs):
        traces.append(1)
        return vfs(emb, obs, params)

    p1, p2 = emb.init(jax.random.PRNGKey(1)), emb.init(jax.random.PRNGKey(2))
    z1, z2 = f(p1, obs), f(p2, obs)
    assert z1.shape == (4, 3) and len(traces) == 1
    assert not np.allclose(z1, z2)
    np.testing.assert_allclose(z1[0], emb(p1, jax.tree.map(lambda x: x[0], obs)), rtol=1e-6)
    g = jax.grad(lambda p: emb(p, obs).sum() + emb.aux_loss(p, None, None))(p1)
    assert g["w"].shape == (11, 3) and float(jnp.abs(g["w"]).sum()) > 0


def test_oracle_critics_follow_the_interface():
    crit = OracleCritics()
    assert crit.dim == 13 and crit.init(jax.random.PRNGKey(0)) == ()
    assert float(crit.aux_loss((), None, None)) == 0.0
    hash(crit)  # a static jit argument
