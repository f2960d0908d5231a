"""One-step models for model-based planning over skills (paper §6, App. A.2): x' = f(x, o).

Every model maps a representation x (any fixed shape) and a skill id o to the predicted x after running
o, so one planner (`vfs_jax.mb.planners`) serves all of them:
- `VectorModel`: an MLP over [x, one-hot(o)] with 3 hidden layers of 500 ReLU units (the paper's VFS
  model), predicting the change x' - x (a held relation or an absent pair leaves x unchanged, so the
  residual form starts at the right answer for most skills). Used for Z (VFS) and for the simulator
  state (the Oracle State row).
- `ImageModel`: the raw-image baseline: a small CNN encoder + 2 FC layers over a reduced-resolution image,
  predicting the next image at the same resolution (the paper uses MobileNetV2; predicting its own latent
  would collapse). Rolled out by feeding its predictions back.
Trained by regression (`ModelFit`, Adam, the PureJaxRL shape: `init(key)`, `chunk(state, data)`): on
`Transitions` the paper's one-step loss; on `Windows` (k consecutive skills of a chained trajectory) the loss of
the model's own k-step rollout, fed its predictions as the planner feeds them (`ModelConfig.unroll`, an option:
a one-step fit compounds its errors over the planner's horizon).
"""

from dataclasses import dataclass

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from vfs_jax import checks
from vfs_jax.nets import MLP, Conv3x3
from vfs_jax.repr.base import over_leading
from vfs_jax.rl import minibatch
from vfs_jax.rl.minibatch import FitState


@dataclass(frozen=True)
class VectorModel:
    """f(x, o) = x + MLP([x, one_hot(o)]) over x f32[..., dim] (any leading dims shared by x and o)."""

    dim: int
    n_skills: int = 90
    hidden: tuple[int, ...] = (500, 500, 500)

    def __post_init__(self):
        if not isinstance(self.dim, int) or self.dim < 1 or not isinstance(self.n_skills, int) or self.n_skills < 1:
            raise ValueError(f"VectorModel: dim and n_skills must be positive ints, got {self.dim}, {self.n_skills}")

    @property
    def shape(self) -> tuple[int, ...]:
        return (self.dim,)

    def init(self, key):
        return MLP(self.hidden, self.dim).init(key, jnp.zeros((self.dim + self.n_skills,)))

    def __call__(self, params, x, o):
        inp = jnp.concatenate([x, jax.nn.one_hot(o, self.n_skills, dtype=x.dtype)], -1)
        return x + MLP(self.hidden, self.dim).apply(params, inp)


class _ImageNet(nn.Module):
    channels: tuple[int, ...]
    hidden: int
    n_skills: int

    @nn.compact
    def __call__(self, img, o):
        h, w, c = img.shape
        x = img
        for ch in self.channels:
            x = nn.relu(Conv3x3(ch, strides=2)(x))
        x = jnp.concatenate([x.reshape(-1), jax.nn.one_hot(o, self.n_skills)], -1)
        x = nn.relu(nn.Dense(self.hidden)(x))
        return img + nn.Dense(h * w * c)(x).reshape(h, w, c)


@dataclass(frozen=True)
class ImageModel:
    """f(img, o): the next image f32[S, S, C] from the image and the skill (CNN encoder + 2 FC)."""

    size: int = 16
    channels_in: int = 4
    n_skills: int = 90
    channels: tuple[int, ...] = (32, 64)
    hidden: int = 512

    @property
    def shape(self) -> tuple[int, ...]:
        return (self.size, self.size, self.channels_in)

    @property
    def _net(self):
        return _ImageNet(self.channels, self.hidden, self.n_skills)

    def init(self, key):
        return self._net.init(key, jnp.zeros(self.shape), jnp.int32(0))

    def __call__(self, params, x, o):
        return over_leading(lambda t: self._net.apply(params, *t), (x, o), 0, lambda t: t[1])


@struct.dataclass
class Transitions:
    x: jax.Array  # f32[n, *shape]
    o: jax.Array  # int32[n]
    x_next: jax.Array  # f32[n, *shape]


@struct.dataclass
class Windows:
    """k consecutive skills of chained trajectories: x f32[n, k + 1, *shape] (the states), o int32[n, k]."""

    x: jax.Array
    o: jax.Array


def windows(x, o, k: int) -> Windows:
    """Every window of `k` consecutive skills of trajectories x [b, L + 1, *shape], o [b, L] (numpy or jax)."""
    x, o = np.asarray(x), np.asarray(o)
    if o.ndim != 2 or x.shape[:2] != (o.shape[0], o.shape[1] + 1):
        raise ValueError(f"windows: x must be [b, L + 1, ...] and o [b, L], got {x.shape} and {o.shape}")
    if not isinstance(k, int) or not 1 <= k <= o.shape[1]:
        raise ValueError(f"windows: k must be an int in [1, {o.shape[1]}] (the trajectories' length), got {k!r}")
    starts = range(o.shape[1] - k + 1)
    wx = np.stack([x[:, t:t + k + 1] for t in starts], 1).reshape(-1, k + 1, *x.shape[2:])
    wo = np.stack([o[:, t:t + k] for t in starts], 1).reshape(-1, k)
    return Windows(jnp.asarray(wx), jnp.asarray(wo, jnp.int32))


@dataclass(frozen=True)
class ModelConfig:
    batch: int = 256
    updates_per_chunk: int = 200
    lr: float = 1e-3  # Adam (paper)
    max_grad_norm: float = 10.0
    unroll: int = 1  # skills per training window: 1 is the paper's one-step loss, k > 1 fits k-step rollouts

    def __post_init__(self):
        checks.positive_ints(self, "batch", "updates_per_chunk", "unroll")
        if not self.lr > 0 or not self.max_grad_norm > 0:
            raise ValueError(f"ModelConfig.lr and max_grad_norm must be > 0, got {self.lr}, {self.max_grad_norm}")


@dataclass(frozen=True)
class ModelFit:
    """Mean-squared-error regression of x' on (x, o) over a `Transitions` dataset held in memory."""

    cfg: ModelConfig
    model: object  # VectorModel or ImageModel

    def _tx(self):
        return minibatch.adam(self.cfg.lr, self.cfg.max_grad_norm)

    def init(self, key) -> FitState:
        return minibatch.init(self._tx(), self.model.init, key)

    def loss(self, params, x, o, x_next):
        return jnp.mean((self.model(params, x, o) - x_next) ** 2)

    def rollout(self, params, x0, o):
        """The model's own predictions f32[k, n, *shape] from x0 [n, ...] under skills o [n, k], each fed back."""
        step = lambda x, ot: (lambda xn: (xn, xn))(self.model(params, x, ot))
        return jax.lax.scan(step, x0, jnp.swapaxes(o, 0, 1))[1]

    def _rollout_sq(self, params, x, o):
        """Squared errors f32[k, n, *shape] of the k-step rollout from each window's first state (x [n, k + 1, ...])."""
        return (self.rollout(params, x[:, 0], o) - jnp.swapaxes(x[:, 1:], 0, 1)) ** 2

    def rollout_loss(self, params, x, o):
        """Mean squared error of the k-step rollout from each window's first state, over its k predictions."""
        return jnp.mean(self._rollout_sq(params, x, o))

    def update(self, ms: FitState, data):
        if isinstance(data, Windows):
            return minibatch.step(self._tx(), ms, self.rollout_loss, data.o.shape[0], self.cfg.batch, (data.x, data.o))
        return minibatch.step(self._tx(), ms, self.loss, data.o.shape[0], self.cfg.batch, (data.x, data.o, data.x_next))

    def chunk(self, ms: FitState, data: Transitions):
        """`updates_per_chunk` updates in one `lax.scan` (jit it)."""
        ms, losses = jax.lax.scan(lambda s, _: self.update(s, data), ms, None, length=self.cfg.updates_per_chunk)
        return ms, {"loss": losses.mean(), "nan_step": ms.nan_step, "updates": ms.updates}

    def _sums(self, params, x, o, xn):
        return jnp.sum((self.model(params, x, o) - xn) ** 2), jnp.sum((x - xn) ** 2)

    def evaluate(self, params, data: Transitions, batch: int = 1024) -> dict:
        """Held-out mean-squared error of the model and of the 'nothing changes' baseline x' = x."""
        f = jax.jit(self._sums)
        n = data.o.shape[0]
        rows = lambda i: (data.x[i:i + batch], data.o[i:i + batch], data.x_next[i:i + batch])
        tot = [f(params, *rows(i)) for i in range(0, n, batch)]
        size = n * int(np.prod(data.x.shape[1:]))
        return {"mse": float(sum(t[0] for t in tot)) / size, "mse_identity": float(sum(t[1] for t in tot)) / size}

    def evaluate_rollout(self, params, data: Windows, batch: int = 1024) -> dict:
        """Held-out mean-squared error of the k-step rollout at each step 1..k (the planner's view of the model)."""
        f = jax.jit(lambda p, x, o: jnp.sum(self._rollout_sq(p, x, o), axis=tuple(range(1, x.ndim))))
        n = data.o.shape[0]
        tot = sum(np.asarray(f(params, data.x[i:i + batch], data.o[i:i + batch])) for i in range(0, n, batch))
        per = tot / (n * int(np.prod(data.x.shape[2:])))
        return {"rollout_mse": [float(v) for v in per]}
