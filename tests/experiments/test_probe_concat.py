"""`experiments.probe_concat`'s derived X: zeros, Z itself, and a layout fingerprint that names the layout and
nothing of the state (so a DDQN that fails on it fails for the layout's name alone); its refusals."""

import jax
import numpy as np
import pytest

import envs.maze as M
from envs.maze import constants as C
from experiments import probe_concat as P
from vfs_jax.repr import OracleCritics
from vfs_jax.repr.encoders import Concat
from vfs_jax.skills import default_library
from vfs_jax.vfs import skill_obs

LIB = default_library()


def _obs(task, seed, turns=0):
    env = M.make(task)
    s = env.reset(jax.random.PRNGKey(seed))
    for _ in range(turns):  # the agent turns in place: the state changes, the layout does not
        s = env.step(s, C.LEFT).state
    return skill_obs(s)


def test_derived_x_zero_same_and_layout():
    z = OracleCritics(LIB)
    a, a_turned, b = _obs("MultiRoom-N4-S5", 0), _obs("MultiRoom-N4-S5", 0, turns=1), _obs("MultiRoom-N4-S5", 1)
    assert not np.array_equal(np.asarray(a.image), np.asarray(a_turned.image))
    zero, same, layout = (P.Derived(z, (), k) for k in ("zero", "same", "layout"))
    np.testing.assert_array_equal(np.asarray(zero((), a)), np.zeros(13))
    np.testing.assert_array_equal(np.asarray(same((), a)), np.asarray(z((), a)))
    la, la_turned, lb = (np.asarray(layout((), o)) for o in (a, a_turned, b))
    assert la.shape == (13,)
    np.testing.assert_array_equal(la, la_turned)  # one layout, two states: one name
    assert np.abs(la - lb).max() > 0.1  # two layouts: two names
    both = Concat(z, layout)
    assert both.dim == 26 and np.asarray(both(((), ()), a)).shape == (26,)


def test_probe_refuses_unknown_variants_and_chunks():
    with pytest.raises(SystemExit, match="not among vfs, zero, same, layout, cpc"):
        P.main(["--variants", "vfs,pca"])
    with pytest.raises(SystemExit, match="--chunks must be >= 1"):
        P.main(["--chunks", "0"])
    with pytest.raises(SystemExit, match="--target-period must be >= 1"):
        P.main(["--target-period", "0"])


def test_scale_applies_to_the_layout_fingerprint_too():
    z = OracleCritics(LIB)
    a = _obs("MultiRoom-N4-S5", 0)
    plain, _ = P.Probe("layout").build(z, ())
    small, _ = P.Probe("layout", scale=0.02).build(z, ())
    np.testing.assert_allclose(np.asarray(small(((), ()), a))[13:], 0.02 * np.asarray(plain(((), ()), a))[13:],
                               rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(small(((), ()), a))[:13], np.asarray(z((), a)))  # Z left as it is
