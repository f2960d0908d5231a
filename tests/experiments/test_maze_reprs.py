"""`experiments.maze_reprs`: every --repr choice's checks, sub-folder, paper row and default tasks, and the
embedding each builds for the DDQN (Z(s), an encoder, or both side by side)."""

import chex
import jax
import jax.numpy as jnp
import pytest

import envs.maze as M
from experiments import maze_reprs as R
from vfs_jax.repr import OracleCritics
from vfs_jax.repr.encoders import Concat, Encoder
from vfs_jax.repr.online import OnlineEncoder
from vfs_jax.vfs import skill_obs


def test_choices_are_checked_with_the_allowed_values():
    with pytest.raises(ValueError, match="--repr must be one of vfs, ae"):
        R.Repr("pca")
    with pytest.raises(ValueError, match="--repr-dim must be >= 1"):
        R.Repr("ae", 0)
    with pytest.raises(ValueError, match="applies to a baseline encoder"):
        R.Repr("vfs", 26)
    for name in ("vfs", "raw", "vae", "curl", "vfs+vae"):
        with pytest.raises(ValueError, match="--standardize-codes applies to an offline encoder"):
            R.Repr(name, standardize=True)


@pytest.mark.parametrize("name,dim,critics,policies,sub,row", [
    ("vfs", 13, "oracle", "oracle", "", "VFS"),
    ("vfs", 13, "learned", "learned", "learned", "VFS"),
    ("vfs", 13, "learned", "oracle", "critics-learned_policies-oracle", "VFS"),
    ("ae", 13, "oracle", "oracle", "ae", "AE"),
    ("curl", 13, "oracle", "learned", "curl_learned-policies", "CURL (online)"),
    ("vae", 26, "oracle", "oracle", "vae_26", "VAE (2x)"),
    ("ae", 65, "oracle", "oracle", "ae_65", "AE (5x)"),
    ("vfs+cpc", 13, "oracle", "oracle", "vfs_cpc", "VFS + CPC"),
    ("vfs+raw", 13, "learned", "learned", "vfs_raw_learned", "VFS + Raw"),
])
def test_sub_folders_and_paper_rows(name, dim, critics, policies, sub, row):
    rep = R.Repr(name, dim)
    assert rep.sub(critics, policies) == sub
    assert rep.paper_row() == row


def test_standardized_codes_have_their_own_folders_and_labels():
    from experiments import maze_summary, maze_tables

    assert R.Repr("cpc", standardize=True).sub("learned", "learned") == "cpc_std_learned"
    assert R.Repr("ae", 26, True).sub("oracle", "oracle") == "ae_26_std"
    assert R.Repr("vfs+cpc", standardize=True).sub("learned", "learned") == "vfs_cpc_std_learned"
    meta = {"repr": "vfs+cpc", "critics": "learned", "policies": "learned", "critic_gate": True, "noop_targets": True,
            "noop_augment": 0.3}
    std = {**meta, "repr_standardize": True}
    assert "standardized codes" not in maze_summary._label(meta)[0]
    assert maze_summary._label(std)[0] == "VFS + CPC (learned critics, learned policies, standardized codes)"
    assert maze_summary._label(std)[1] == "VFS + CPC"  # beside the paper's row all the same
    assert "standardized codes" in maze_tables.vfs_label(std) and "--standardize-codes" in maze_tables.row_note(
        {**std, "repr_dir": "runs/repr/cpc/cpu"})


def test_the_cpu_preset_trains_each_kind_of_row_on_its_tables_tasks():
    all_tasks = ("a", "b")
    assert R.Repr("vfs").default_tasks(all_tasks, "cpu") == all_tasks
    assert R.Repr("raw").default_tasks(all_tasks, "cpu") == R.BASELINE_TASKS
    assert R.Repr("vfs+ae").default_tasks(all_tasks, "cpu") == R.COMBO_TASKS
    assert R.Repr("curl", 65).default_tasks(all_tasks, "cpu") == R.ABLATION_TASKS
    assert R.Repr("raw").default_tasks(all_tasks, "full") == all_tasks


def _obs(n=2):
    s = jax.vmap(M.make("KeyCorridorGoal-S3R3").reset)(jax.random.split(jax.random.PRNGKey(0), n))
    return skill_obs(s)


def test_build_gives_z_an_encoder_or_both():
    z = OracleCritics()
    assert R.Repr("vfs").build(z, ()) == (z, ())
    online, p = R.Repr("vae", 6).build(z, ())
    assert isinstance(online, OnlineEncoder) and online.kind == "vae" and online.dim == 6 and p == ()
    both, p = R.Repr("vfs+vae").build(z, ())
    assert isinstance(both, Concat) and both.online and both.dim == 26 and p == ()


def test_online_concat_trains_x_alone_with_z_fixed_inside():
    """VFS + an online X: the params are X's; Z (here a frozen encoder with params) is read as it is, with
    no gradient into it; X's auxiliary loss is the embedding's."""
    obs = _obs()
    z = Encoder(dim=5)
    zp = z.init(jax.random.PRNGKey(3))
    x = OnlineEncoder("curl", dim=4)
    both = Concat(z, x, z_params=zp)
    p = both.init(jax.random.PRNGKey(1))
    chex.assert_trees_all_equal_structs(p, x.init(jax.random.PRNGKey(1)))
    out = jax.jit(both)(p, obs)
    chex.assert_shape(out, (2, 9))
    chex.assert_trees_all_close(out[:, :5], z(zp, obs), atol=1e-6)
    chex.assert_trees_all_close(out[:, 5:], x(p, obs), atol=1e-6)
    key = jax.random.PRNGKey(2)
    assert float(both.aux_loss(p, obs, key)) == pytest.approx(float(x.aux_loss(p, obs, key)), rel=1e-6)
    g = jax.grad(lambda q: both(q, obs).sum() + both.aux_loss(q, obs, key))(p)
    assert any(float(jnp.abs(a).sum()) > 0 for a in jax.tree.leaves(g["encoder"]))


def test_frozen_concat_keeps_both_params():
    both = Concat(OracleCritics(), Encoder(dim=4))
    assert not both.online and float(both.aux_loss((), None, None)) == 0.0
    zp, xp = both.init(jax.random.PRNGKey(0))
    assert zp == () and "params" in xp
    chex.assert_shape(both((zp, xp), _obs(3)), (3, 17))
