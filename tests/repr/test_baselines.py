"""The offline representation baselines (AE, CPC): objectives on hand cases, the encoders' interface,
the observation transitions, and that each loss drops on a small fixed dataset."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from envs.maze import constants as C
from vfs_jax.nets import N_TYPES
from vfs_jax.repr import OracleCritics
from vfs_jax.repr import baselines as B
from vfs_jax.repr.dataset import collect
from vfs_jax.repr.encoders import N_STATES, Concat, Encoder, padded
from vfs_jax.repr.fit import OfflineConfig, OfflineFit
from vfs_jax.skills.starts import StartSampler
from vfs_jax.vfs import SkillObs, skill_obs

TASK = "KeyCorridorGoal-S3R3"


@pytest.fixture(scope="module")
def data():
    sampler = StartSampler((TASK,), walkers=16, pool_size=16, size=7)
    return collect(sampler, jax.random.PRNGKey(0), 384)


def test_info_nce_on_a_hand_example():
    b, s = 4, 3.0
    a, p = s * jnp.eye(b), jnp.eye(b)
    loss, acc = B.info_nce(a, p, jnp.eye(b))
    # scores s on the diagonal, 0 elsewhere: -log(e^s / (e^s + b - 1)) = log(1 + (b - 1) e^-s)
    np.testing.assert_allclose(loss, np.log1p((b - 1) * np.exp(-s)), rtol=1e-5)
    assert acc == 1.0
    loss2, acc2 = B.info_nce(a, p[::-1], jnp.eye(b))  # the positives shuffled: each row's best is wrong
    assert acc2 == 0.0 and loss2 > loss


def test_info_nce_with_the_present_as_a_negative():
    b, s = 4, 3.0
    a, p = s * jnp.eye(b), jnp.eye(b)
    present = 0.5 * jnp.eye(b)  # each row's present scores s / 2 against its anchor, the others 0
    loss, acc = B.info_nce(a, p, jnp.eye(b), present)
    # one more candidate per row: -log(e^s / (e^s + (b - 1) + e^(s/2)))
    np.testing.assert_allclose(loss, np.log1p(((b - 1) + np.exp(s / 2)) * np.exp(-s)), rtol=1e-5)
    assert acc == 1.0
    # a code that does not move along the pair (next == present) cannot tell its positive from the present:
    # at best a tie, so the loss is at least log 2 however the batch's other rows score
    tied, acc_tied = B.info_nce(a, p, jnp.eye(b), p)
    assert float(tied) >= np.log(2) - 1e-6
    # the objective reads its anchor as the present only with negatives="batch+present"
    za = jnp.eye(3)
    batch_only = B.info_nce(za, za, jnp.eye(3))[0]
    with_present = B.info_nce(za, za, jnp.eye(3), za)[0]
    assert float(with_present) > float(batch_only)


def test_cpc_negatives_are_checked_and_recorded():
    assert B.make("cpc").negatives == "batch"  # the tables' encoders; batch+present is the option
    assert B.make("cpc", negatives="batch+present").negatives == "batch+present"
    assert B.objective_options(B.make("cpc", negatives="batch+present")) == {"negatives": "batch+present",
                                                                           "view": "grid"}
    assert B.objective_options(B.make("ae")) == {}
    with pytest.raises(ValueError, match="CPC.negatives must be one of .*batch\\+present"):
        B.CPC(negatives="layout")
    with pytest.raises(ValueError, match="negatives and view apply to CPC only"):
        B.make("ae", negatives="batch")


def test_egocentric_view_centres_and_turns_to_the_agent(tmp_path):
    from vfs_jax.repr.encoders import egocentric

    size, half = 25, 12
    for d in range(4):
        img = np.full((size, size, 3), (C.EMPTY, 0, 0), np.uint8)
        x, y = 10, 7
        img[x, y] = (C.AGENT, 0, d)
        dx, dy = C.DIR_TO_VEC[d]
        img[x + dx, y + dy] = (C.KEY, 1, 0)  # the cell in front of the agent
        img[0, 0] = (C.BALL, 2, 0)  # far from the agent: beyond the window's reach for some headings
        one = SkillObs(image=jnp.asarray(img)[None], carrying=jnp.zeros((1, 2), jnp.uint8))
        out = np.asarray(egocentric(one).image[0])
        assert tuple(out[half, half]) == (C.AGENT, 0, d)
        assert tuple(out[half + 1, half]) == (C.KEY, 1, 0)  # in front, whatever the heading
    # one layout, the agent moved by one cell: the window moves with it
    img = np.full((size, size, 3), (C.EMPTY, 0, 0), np.uint8)
    img[3, 3] = (C.AGENT, 0, 0)
    out = np.asarray(egocentric(SkillObs(image=jnp.asarray(img), carrying=jnp.zeros(2, jnp.uint8))).image)
    assert tuple(out[half, half]) == (C.AGENT, 0, 0)
    assert (out[: half - 3, :, 0] == C.WALL).all()  # beyond the grid's left edge: walls
    enc = Encoder(8, size, view="egocentric")
    assert np.asarray(enc(enc.init(jax.random.PRNGKey(0)), SkillObs(image=jnp.asarray(img),
                                                                     carrying=jnp.zeros(2, jnp.uint8)))).shape == (8,)
    with pytest.raises(ValueError, match="Encoder.view must be one of"):
        Encoder(8, size, view="top")
    obj = B.make("cpc", view="egocentric")
    assert obj.embed.view == "egocentric"
    params = obj.init(jax.random.PRNGKey(1))["encoder"]
    B.save_encoder(tmp_path, "cpc", obj.embed, params, options=B.objective_options(obj))
    name, embed, loaded = B.load_encoder(tmp_path)  # the view comes back from encoder.json
    assert name == "cpc" and embed == obj.embed and embed.view == "egocentric"
    o = SkillObs(image=jnp.asarray(img), carrying=jnp.zeros(2, jnp.uint8))
    chex.assert_trees_all_close(embed(loaded, o), obj.embed(params, o), atol=1e-6)
    with pytest.raises(ValueError, match="apply to CPC only"):
        B.make("ae", view="egocentric")


def test_reconstruction_loss_is_zero_when_exact_and_log_k_when_uniform():
    img = jnp.array([[[2, 1, 0], [10, 3, 3]]], jnp.uint8)[None]  # [1, 1, 2, 3]: a wall, the agent facing up
    obs = SkillObs(image=img, carrying=jnp.array([[5, 4]], jnp.uint8))
    one_hot = lambda i, n: 100.0 * jax.nn.one_hot(i, n)
    cells = jnp.concatenate([one_hot(img[..., 0], N_TYPES), one_hot(img[..., 1], 6),
                             one_hot(img[..., 2], N_STATES)], axis=-1)
    carry = jnp.concatenate([one_hot(obs.carrying[..., 0], N_TYPES), one_hot(obs.carrying[..., 1], 6)], axis=-1)
    assert float(B.reconstruction_loss(cells, carry, obs)) < 1e-6
    assert float(B.cell_accuracy(cells, obs)) == 1.0
    uniform = B.reconstruction_loss(jnp.zeros_like(cells), jnp.zeros_like(carry), obs)
    np.testing.assert_allclose(uniform, 2 * np.log(N_TYPES) + 2 * np.log(6) + np.log(N_STATES), rtol=1e-6)


def test_transitions_follow_one_skill_execution(data):
    obs, nxt = data["obs"], data["next"]
    n = obs.image.shape[0]
    assert n == 384 and obs.image.dtype == np.uint8
    chex.assert_shape([obs.image, nxt.image], (n, 7, 7, 3))
    chex.assert_shape([obs.carrying, nxt.carrying], (n, 2))
    moved = (obs.image != nxt.image).any(axis=(1, 2, 3)) | (obs.carrying != nxt.carrying).any(axis=1)
    assert moved.all()  # no-op skills and episode restarts are dropped
    # the same layout on both sides (a restart would change the walls)
    wall = lambda o: o.image[..., 0] == 2
    assert (wall(obs) == wall(nxt)).all()


def test_encoder_reads_any_grid_padded_and_concat_has_both_widths():
    env = M.make(TASK)
    s = env.reset(jax.random.PRNGKey(1))
    obs = skill_obs(s)
    enc = Encoder(dim=13)
    params = enc.init(jax.random.PRNGKey(0))
    z = jax.jit(enc)(params, obs)
    chex.assert_shape(z, (13,))
    chex.assert_trees_all_close(z, jax.jit(enc)(params, padded(obs)), atol=1e-6)  # padding is the encoder's own
    both = Concat(OracleCritics(), enc)
    zz = jax.jit(both)(both.init(jax.random.PRNGKey(0)), jax.tree.map(lambda x: jnp.stack([x, x]), obs))
    chex.assert_shape(zz, (2, 26))
    assert both.dim == 26


def test_unknown_method_names_the_allowed_ones():
    with pytest.raises(ValueError, match="ae"):
        B.make("pca")
    with pytest.raises(ValueError, match="batch"):
        OfflineConfig(batch=0)


@pytest.mark.parametrize("method", B.METHODS)
def test_each_objective_loss_drops_on_a_fixed_dataset(data, method, tmp_path):
    obj = B.make(method, dim=8, size=7)
    fit = OfflineFit(OfflineConfig(batch=32, updates_per_chunk=40, lr=2e-3), obj)
    chunk = jax.jit(fit.chunk)
    fs = fit.init(jax.random.PRNGKey(0))
    fixed = jax.tree.map(lambda x: x[:64], data)  # the same batch before and after training
    loss = jax.jit(lambda p: obj.loss(p, fixed, jax.random.PRNGKey(1))[0])
    first = loss(fs.params)
    for _ in range(3):
        fs, m = chunk(fs, data)
    assert int(m["nan_step"]) == -1 and int(m["updates"]) == 120
    assert float(loss(fs.params)) < 0.7 * float(first), (method, float(first), float(loss(fs.params)))
    # the trained encoder round-trips through disk and embeds the same
    B.save_encoder(tmp_path, method, obj.embed, fs.params["encoder"])
    name, embed, params = B.load_encoder(tmp_path)
    assert name == method and embed == obj.embed
    o = jax.tree.map(lambda x: x[:5], data["obs"])
    chex.assert_trees_all_close(embed(params, o), obj.embed(fs.params["encoder"], o), atol=1e-6)


def test_standardized_codes_have_mean_0_and_std_1_on_the_stats_data(data, tmp_path):
    """`code_stats` + `load_encoder(standardize=True)`: the same encoder, its last layer rescaled so the codes of the
    observations the stats came from have mean 0 and std 1 per dimension; each code is the raw one standardized."""
    obj = B.make("cpc", dim=6, size=7)
    params = obj.init(jax.random.PRNGKey(3))["encoder"]
    obs = data["obs"]
    mean, std = B.code_stats(obj.embed, params, obs, batch=100)  # batches that do not divide the 384 observations
    raw = np.asarray(obj.embed(params, obs))
    chex.assert_shape((mean, std), (6,))
    np.testing.assert_allclose(mean, raw.mean(0), atol=1e-5)
    np.testing.assert_allclose(std, raw.std(0), rtol=1e-4)
    B.save_encoder(tmp_path, "cpc", obj.embed, params, (mean, std))
    _, embed, sp = B.load_encoder(tmp_path, standardize=True)
    z = np.asarray(embed(sp, obs))
    np.testing.assert_allclose(z.mean(0), 0.0, atol=1e-4)
    np.testing.assert_allclose(z.std(0), 1.0, rtol=1e-3)
    np.testing.assert_allclose(z, (raw - mean) / std, rtol=1e-4, atol=1e-4)
    _, _, rp = B.load_encoder(tmp_path)  # the raw codes unless asked
    chex.assert_trees_all_close(embed(rp, obs), raw, atol=1e-6)
    with pytest.raises(ValueError, match=r"stats must be \(mean, std\) of shape \(6,\)"):
        B.save_encoder(tmp_path, "cpc", obj.embed, params, (mean[:3], std))


def test_standardizing_an_encoder_saved_without_stats_names_the_fix(tmp_path):
    obj = B.make("ae", dim=4, size=7)
    B.save_encoder(tmp_path, "ae", obj.embed, obj.init(jax.random.PRNGKey(0))["encoder"])
    with pytest.raises(ValueError, match="holds no code stats.*train_repr --method ae"):
        B.load_encoder(tmp_path, standardize=True)
