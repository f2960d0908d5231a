"""Policy evaluation of the table-top skills on collected data: V_o(s) by masked regression (issue 14).

Each transition (obs, o, obs') of the skill data gives the executed skill's exact value gamma ** T *
1{success} (execution is deterministic). Two kinds of skills need no physics to be evaluated: one whose
relation already holds ends at once as a success (V = 1) and one whose A or B is absent is a no-op (V =
0); the collector stores these zero-step outcomes (`closed` in the shards, 1 or 0 exactly). So every
observation has exact targets for its held and absent skills and one executed skill; all other outputs
are masked. The loss is the cross-entropy of the sigmoid outputs against these soft targets. The
trainer follows the PureJaxRL shape: `init(key) -> FitState`, `chunk(state, data) -> (state, metrics)`.
"""

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from vfs_jax import checks
from vfs_jax.rl import minibatch
from vfs_jax.rl.minibatch import FitState


def targets(closed: np.ndarray, skill: np.ndarray, value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(target f32[n, k], weight f32[n, k]) of n transitions: the zero-step outcomes (closed form 1 or 0,
    exact) of every skill, and the executed skill's observed value; weight 0 elsewhere. The three cases
    (absent pairs, held relations, executed moves) weigh the same in all: absent pairs are ~90% of the
    known targets and executed moves ~1%, so an unweighted loss learned little but "absent"."""
    absent, held = closed <= 1e-6, closed >= 1.0 - 1e-6
    target = np.where(held, 1.0, 0.0).astype(np.float32)
    rows = np.arange(len(skill))
    target[rows, skill] = value
    executed = np.zeros_like(held)
    executed[rows, skill] = True
    cases = [absent & ~executed, held & ~executed, executed]
    total = sum(c.sum() for c in cases)
    weight = np.zeros(closed.shape, np.float32)
    for c in cases:
        if c.any():
            weight[c] = total / (len(cases) * c.sum())
    return target, weight


@struct.dataclass
class Dataset:
    obs: object  # the critics' input, leading axis n (a CameraObs or a state array)
    target: jax.Array  # f32[n, k]
    weight: jax.Array  # f32[n, k]: each target's weight (0: unknown)
    aux: jax.Array | None = None  # optional privileged supervision of the same observations (`FitConfig.aux_weight`)


@dataclass(frozen=True)
class FitConfig:
    batch: int = 64
    updates_per_chunk: int = 100
    lr: float = 1e-3
    max_grad_norm: float = 1.0
    aux_weight: float = 0.0  # weight of `critics.supervision(params, obs, aux)` (0: pure policy evaluation)
    decay_steps: int = 0  # > 0: cosine decay of lr to zero over this many updates (`minibatch.adam`); 0: constant

    def __post_init__(self):
        checks.positive_ints(self, "batch", "updates_per_chunk")
        if not isinstance(self.decay_steps, int) or self.decay_steps < 0:
            raise ValueError(f"FitConfig.decay_steps must be an int >= 0 (0: constant lr), got {self.decay_steps!r}")
        if self.aux_weight < 0:
            raise ValueError(f"FitConfig.aux_weight must be >= 0, got {self.aux_weight}")
        if self.lr <= 0 or self.max_grad_norm <= 0:
            raise ValueError(f"FitConfig.lr and max_grad_norm must be > 0, got {self.lr}, {self.max_grad_norm}")


@dataclass(frozen=True)
class ValueFit:
    cfg: FitConfig
    critics: object  # an Embed with `logits(params, obs)` (ImageCritics, StateCritics)

    def _tx(self):
        return minibatch.adam(self.cfg.lr, self.cfg.max_grad_norm, self.cfg.decay_steps)

    def init(self, key) -> FitState:
        return minibatch.init(self._tx(), self.critics.init, key)

    def loss(self, params, obs, target, weight, aux=None):
        """Weighted cross-entropy (soft targets) [+ aux_weight x the critics' supervision], and the
        weighted mean |V_hat - target|."""
        logit = self.critics.logits(params, obs)
        m = weight.astype(jnp.float32)
        ce = (optax.sigmoid_binary_cross_entropy(logit, target) * m).sum() / jnp.maximum(m.sum(), 1.0)
        mae = (jnp.abs(jax.nn.sigmoid(logit) - target) * m).sum() / jnp.maximum(m.sum(), 1.0)
        if aux is not None and self.cfg.aux_weight > 0:
            ce = ce + self.cfg.aux_weight * self.critics.supervision(params, obs, aux)
        return ce, mae

    def update(self, fs: FitState, data: Dataset):
        fs, (loss, mae) = minibatch.step(self._tx(), fs, self.loss, data.target.shape[0], self.cfg.batch,
                                         (data.obs, data.target, data.weight, data.aux), has_aux=True)
        return fs, {"loss": loss, "mae": mae}

    def chunk(self, fs: FitState, data: Dataset):
        """`updates_per_chunk` updates in one `lax.scan` (jit it; the path on accelerators)."""
        fs, ms = jax.lax.scan(lambda s, _: self.update(s, data), fs, None, length=self.cfg.updates_per_chunk)
        return fs, self._summary(fs, ms)

    def _summary(self, fs, ms):
        return {"loss": ms["loss"].mean(), "mae": ms["mae"].mean(), "nan_step": fs.nan_step, "updates": fs.updates}


@functools.lru_cache(maxsize=None)
def _embed(critics):
    return jax.jit(critics.__call__)


def in_batches(fn, obs, batch: int = 256):
    """`fn(obs)` over a dataset's observations (any pytree, leading axis n) `batch` at a time, as numpy (`fn`
    may return a pytree)."""
    n = jax.tree.leaves(obs)[0].shape[0]
    parts = [fn(jax.tree.map(lambda x: x[i:i + batch], obs)) for i in range(0, n, batch)]
    return jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs]), *parts)


def predict(critics, params, obs, batch: int = 256) -> np.ndarray:
    """f32[n, k]: the critics' values over a dataset's observations, `batch` at a time."""
    return in_batches(functools.partial(_embed(critics), params), obs, batch)
