"""The representation baselines' objectives (paper §5.1, App. A.1): what an encoder learns from when it
does not learn the skills' values. Each is a frozen dataclass with `init(key) -> params` (a dict whose
"encoder" entry is the `Encoder`'s params), `loss(params, batch, key) -> (loss, metrics)` over a batch
of observation transitions {"obs", "next"} (`vfs_jax.repr.dataset`), and `embed` (the `Encoder`).

- `AE`: reconstruct every cell's (type, colour, state) and the carried object (cross-entropy).
- `CPC`: InfoNCE (van den Oord et al. 2018) between an observation's embedding and the next one's along
  a skill rollout, a bilinear score, the batch's other next observations as negatives; with
  `negatives="batch+present"` also the anchor's own observation. The batch's others come from other layouts,
  which a code that only names the layout tells apart (the default's codes: consecutive states 0.06 of a random
  pair's distance apart); the present differs from the positive only by the skill's effect (0.13 apart, session
  39, which did not make the DDQN over VFS + CPC learn: docs/BENCHMARKS.md). `view="egocentric"` has its
  encoder read the grid re-centred on the agent (`encoders.egocentric`).
Trained offline by `vfs_jax.repr.fit`; `save_encoder` / `load_encoder` put the encoder on disk for the
DDQN (`experiments.train_maze --repr`), with its codes' per-dimension mean and std on the training data
(`code_stats`), so the DDQN can read them standardized (`load_encoder(standardize=True)`): a CPC code's
scale is whatever InfoNCE left (per-dimension std 2.2-3.2 in `results/repr/cpc/metrics.json`), against
Z(s) in [0, 1].
"""

import json
import pathlib
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import optax

from envs.maze import constants as C
from vfs_jax.nets import N_TYPES
from vfs_jax.repr.encoders import FEATURES, SIZE, Encoder, GridDecoder, padded
from vfs_jax.vfs import SkillObs

METHODS = ("ae", "cpc")
CPC_NEGATIVES = ("batch", "batch+present")  # `CPC.negatives`: what each anchor's positive is told apart from


def reconstruction_loss(cells, carry, obs: SkillObs) -> jax.Array:
    """Mean over the batch of the per-cell cross-entropies of (type, colour, state), averaged over the
    cells, plus the carried object's (type, colour) cross-entropy. `obs` is padded to the logits' grid."""
    t, col, st = (obs.image[..., i].astype(jnp.int32) for i in range(3))
    split = (N_TYPES, N_TYPES + C.NUM_COLORS)
    lt, lc, ls = jnp.split(cells, split, axis=-1)
    ce = optax.softmax_cross_entropy_with_integer_labels
    per_cell = ce(lt, t) + ce(lc, col) + ce(ls, st)
    ct, cc = jnp.split(carry, (N_TYPES,), axis=-1)
    per_carry = ce(ct, obs.carrying[..., 0].astype(jnp.int32)) + ce(cc, obs.carrying[..., 1].astype(jnp.int32))
    return per_cell.mean(axis=(-2, -1)).mean() + per_carry.mean()


def cell_accuracy(cells, obs: SkillObs) -> jax.Array:
    """Fraction of cells whose (type, colour, state) are all decoded right."""
    split = (N_TYPES, N_TYPES + C.NUM_COLORS)
    pred = [jnp.argmax(x, axis=-1) for x in jnp.split(cells, split, axis=-1)]
    ok = jnp.ones(pred[0].shape, bool)
    for i, p in enumerate(pred):
        ok = ok & (p == obs.image[..., i].astype(jnp.int32))
    return ok.mean()


def gaussian_latent(out, dim: int, key) -> tuple[jax.Array, jax.Array]:
    """(z, KL): a VAE's sample from an encoder output [..., 2 dim] read as (mean, log-variance clipped to
    [-10, 10]), by the reparameterisation trick, and the batch mean of KL(q || N(0, I)). The maze's online
    VAE and the table-top VAE share it."""
    mean, logvar = out[..., :dim], jnp.clip(out[..., dim:], -10.0, 10.0)
    z = mean + jnp.exp(0.5 * logvar) * jax.random.normal(key, mean.shape)
    return z, 0.5 * (jnp.exp(logvar) + mean ** 2 - 1.0 - logvar).sum(-1).mean()


def info_nce(anchors, positives, w, present=None) -> tuple[jax.Array, jax.Array]:
    """(loss, accuracy): InfoNCE with bilinear scores s_ij = a_i W p_j; row i's positive is p_i, the other
    rows' positives its negatives, and with `present` [B, d] also present_i (its score a_i W present_i, one
    more candidate per row). Accuracy: how often the positive scores highest."""
    scores = anchors @ w @ positives.T
    if present is not None:
        scores = jnp.concatenate([scores, jnp.einsum("id,de,ie->i", anchors, w, present)[:, None]], axis=1)
    labels = jnp.arange(anchors.shape[0])
    loss = optax.softmax_cross_entropy_with_integer_labels(scores, labels).mean()
    return loss, (jnp.argmax(scores, axis=-1) == labels).mean()


@dataclass(frozen=True)
class _Objective:
    """What every offline objective has: its size and the `Encoder` it trains."""

    dim: int = 13
    size: int = SIZE
    features: int = FEATURES  # the encoder's conv channels (`experiments.bench_repr` times several)
    embed: Encoder = field(init=False)

    def __post_init__(self):
        object.__setattr__(self, "embed", Encoder(self.dim, self.size, self.features))


@dataclass(frozen=True)
class AE(_Objective):
    """An autoencoder: encoder to `dim`, `GridDecoder` back to the cells."""

    name = "ae"

    @property
    def decoder(self) -> GridDecoder:
        return GridDecoder(self.size)

    def init(self, key):
        ke, kd = jax.random.split(key)
        return {"encoder": self.embed.init(ke), "decoder": self.decoder.init(kd, jnp.zeros((1, self.dim)))}

    def loss(self, params, batch, key):
        obs = padded(batch["obs"], self.size)
        cells, carry = self.decoder.apply(params["decoder"], self.embed(params["encoder"], obs))
        return reconstruction_loss(cells, carry, obs), {"cell_accuracy": cell_accuracy(cells, obs)}


@dataclass(frozen=True)
class CPC(_Objective):
    """Contrastive predictive coding over one step: InfoNCE between Z(o_t) and Z(o_t+1); `negatives`: the
    batch's other next observations ("batch", the default), or those and o_t itself ("batch+present")."""

    negatives: str = "batch"
    view: str = "grid"  # `Encoder.view` of its encoder: the padded grid, or "egocentric" (centred on the agent)
    name = "cpc"

    def __post_init__(self):
        if self.negatives not in CPC_NEGATIVES:
            raise ValueError(f"CPC.negatives must be one of {CPC_NEGATIVES}, got {self.negatives!r}")
        object.__setattr__(self, "embed", Encoder(self.dim, self.size, self.features, view=self.view))

    def init(self, key):
        return {"encoder": self.embed.init(key), "w": jnp.eye(self.dim, dtype=jnp.float32)}

    def loss(self, params, batch, key):
        za = self.embed(params["encoder"], batch["obs"])
        zp = self.embed(params["encoder"], batch["next"])
        loss, acc = info_nce(za, zp, params["w"], za if self.negatives == "batch+present" else None)
        return loss, {"accuracy": acc}


def make(method: str, dim: int = 13, size: int = SIZE, features: int = FEATURES, negatives: str | None = None,
         view: str | None = None):
    """The objective of a baseline by name; a ValueError names the allowed ones. `negatives`, `view`: CPC's
    (`CPC_NEGATIVES`, default "batch"; `encoders.VIEWS`, default "grid")."""
    if method not in METHODS:
        raise ValueError(f"representation method must be one of {METHODS}, got {method!r}")
    if method == "cpc":
        return CPC(dim, size, features, negatives or "batch", view or "grid")
    if negatives is not None or view is not None:
        raise ValueError(f"negatives and view apply to CPC only, got method {method!r}")
    return AE(dim, size, features)


INFO = "encoder.json"


def code_stats(embed: Encoder, params, obs: SkillObs, batch: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """(mean, std) f32[dim] of the encoder's codes over `obs` (the training observations), in batches."""
    f = jax.jit(lambda o: embed(params, o))
    n = len(obs.image)
    codes = np.concatenate([np.asarray(f(jax.tree.map(lambda x: x[i:i + batch], obs))) for i in range(0, n, batch)])
    return codes.mean(0).astype(np.float32), codes.std(0).astype(np.float32)


def standardized(params, mean, std, floor: float = 1e-6):
    """The encoder's params with (code - mean) / std folded into its last dense layer (`GridEncoder.fc1`):
    the same encoder, codes of mean 0 and std 1 per dimension on the data the stats came from."""
    mean, std = np.asarray(mean, np.float32), np.maximum(np.asarray(std, np.float32), floor)
    fc = params["params"]["fc1"]
    fc1 = {"kernel": np.asarray(fc["kernel"]) / std, "bias": (np.asarray(fc["bias"]) - mean) / std}
    return {**params, "params": {**params["params"], "fc1": fc1}}


def objective_options(obj) -> dict:
    """What an objective was trained with beyond its method and size (CPC's negatives and view, {} for AE):
    kept in its run config, metrics and encoder.json."""
    return {"negatives": obj.negatives, "view": obj.view} if isinstance(obj, CPC) else {}


def save_encoder(out, method: str, embed: Encoder, params, stats=None, options=None) -> pathlib.Path:
    """Write a trained encoder to `<out>/encoder` (orbax) with its construction in `<out>/encoder.json`, and
    `stats` (`code_stats`: mean, std) and the objective's `options` (`objective_options`) there when given."""
    import orbax.checkpoint as ocp

    out = pathlib.Path(out)
    path = (out / "encoder").resolve()
    with ocp.StandardCheckpointer() as ck:
        ck.save(path, params, force=True)
    info = {"method": method, "dim": embed.dim, "size": embed.size, "features": embed.features, "hidden": embed.hidden,
            **(options or {})}
    if stats is not None:
        mean, std = (np.asarray(x, np.float32) for x in stats)
        if mean.shape != (embed.dim,) or std.shape != (embed.dim,):
            raise ValueError(f"stats must be (mean, std) of shape ({embed.dim},), got {mean.shape}, {std.shape}")
        info.update(code_mean=mean.tolist(), code_std=std.tolist())
    (out / INFO).write_text(json.dumps(info))
    return path


def load_encoder(out, standardize: bool = False) -> tuple[str, Encoder, dict]:
    """(method, embed, params) of a `train_repr --out` folder; a clear error when it is missing. `standardize`:
    the codes come out standardized by the stats `save_encoder` wrote (`standardized`)."""
    import orbax.checkpoint as ocp

    out = pathlib.Path(out)
    if not (out / INFO).exists():
        raise FileNotFoundError(f"{out / INFO} not found: run `python -m experiments.train_repr --out {out}` first")
    info = json.loads((out / INFO).read_text())
    if standardize and "code_std" not in info:
        raise ValueError(f"{out / INFO} holds no code stats (written before session 38): re-run "
                         f"`python -m experiments.train_repr --method {info['method']} --out {out}` (it resumes the "
                         "fit and writes them), or read the raw codes (standardize=False)")
    embed = Encoder(info["dim"], info["size"], info["features"], info["hidden"], info.get("view", "grid"))
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, embed.init(jax.random.PRNGKey(0)))
    with ocp.StandardCheckpointer() as ck:
        params = ck.restore((out / "encoder").resolve(), abstract)
    params = jax.tree.map(np.asarray, params)
    if standardize:
        params = standardized(params, info["code_mean"], info["code_std"])
    return info["method"], embed, params
