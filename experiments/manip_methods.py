"""The three table-top representations of Table 3 under one model and planner (issue "VFS-MB").

Each `Method` says how a state is represented (x), which skills the planner may sample, how x is scored
against the goal's x, and which one-step model predicts it:
- **VFS**: x = Z, the 90 learned critic values from the camera (`ImageCritics`); valid skills are those
  whose value reads above `VALID` (the critics say A and B are on the table); cost ||Z - Z_g||^2.
- **Oracle State**: x = the privileged state vector (`Obs.vector`); valid = A and B present; cost: squared
  distance of the object positions to the goal state's.
- **Raw Image**: x = the camera image pooled to 16x16 (RGB in [0, 1], depth in metres); cost: pixel MSE
  to the goal image. It is given the true "A and B on the table" mask, which favours the baseline.
- **VFS exact** (an ablation, not in the default methods): x = the closed-form values from the privileged
  state (`envs.manip.env.vector_values`), the Z that perfect critics would give; it separates the critics'
  error from the model's and the planner's.
- **VFS gated** (an ablation): VFS with each value set to 0 where the critics' presence head reads A or B
  off the table (`ImageCritics.gated`), the zero the skill semantics give absent pairs.
- Score `held` (an ablation, `train_manip --score held`, for the methods over skill values): the squared distance
  over the dims where the goal's Z reads a held relation (>= `HELD`) only, so the planner is asked for every
  relation the goal image shows and for nothing else (the paper's MSE also asks that every other pair keep the
  goal scene's "movable" value).
- **VAE** / **CPC** (issue 17): x = a 100-d embedding of that pooled image (`vfs_jax.repr.image_baselines`,
  trained offline on the training shards' images), the VFS model over it, cost ||x - x_g||^2; given the
  true mask as Raw Image is.
"""

import dataclasses
from dataclasses import dataclass, field
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from envs.manip import goals
from envs.manip import skills as mskills
from envs.manip.env import vector_values
from vfs_jax.mb.model import ImageModel, VectorModel
from vfs_jax.mb.planners import squared_distance
from vfs_jax.repr.image_critics import CameraObs

VALID = 0.35  # a value above this: the critics see A and B on the table (absent pairs read 0, moves ~0.75)
HELD = 0.9  # a value at or above this: the relation holds (held pairs read 1, moves ~0.75 = 0.98 ** 14)
SCORES = ("mse", "held")  # the planner's score of x against the goal's x: the method's own, or `held_distance`
VALUE_METHODS = ("VFS", "VFS exact", "VFS gated")  # x = the 90 skill values: the methods `held` applies to
METHODS = ("VFS", "Oracle State", "Raw Image", "VAE", "CPC")
ABLATIONS = ("VFS exact", "VFS gated")  # run only when named in --methods
ALL = METHODS + ABLATIONS
READS_CRITICS = ("VFS", "VFS gated")  # the methods over the learned critics
ENCODED = {"VAE": "vae", "CPC": "cpc"}  # methods over an offline image encoder -> its objective
_A, _B = (np.asarray(x) for x in mskills.skill_objects(jnp.arange(mskills.N_SKILLS)))


def pool(rgb, depth_mm, size: int):
    """f32[..., size, size, 4]: the camera image average-pooled to `size` (rgb in [0, 1], depth in m)."""
    x = jnp.concatenate([jnp.asarray(rgb, jnp.float32) / 255.0, jnp.asarray(depth_mm, jnp.float32)[..., None] / 1000.0],
                        -1)
    s = x.shape[-2]
    f = s // size
    lead = x.shape[:-3]
    return x.reshape(*lead, size, f, size, f, 4).mean((-4, -2))


def present_mask(state_vec):
    """bool[..., 90]: A and B on the table, from the state vector (`Obs.vector`)."""
    on = state_vec[..., 3 * goals.N: 4 * goals.N] > 0.5
    return on[..., _A] & on[..., _B]


def position_distance(x, goal):
    """Squared distance of the task objects' positions (the first 30 entries of the state vector)."""
    n = 3 * goals.N
    return ((x[..., :n] - goal[None, :n]) ** 2).sum(-1)


def held_distance(x, goal):
    """Squared distance over the dims where the goal reads a held relation (goal >= HELD); x [K, 90]."""
    w = (goal >= HELD).astype(x.dtype)
    return (((x - goal[None]) ** 2) * w[None]).reshape(x.shape[0], -1).sum(-1)


@dataclass(frozen=True)
class Method:
    name: str
    model: object
    # not part of equality / hash: a method re-scored by `scored` shares the compiled observation of the original
    # (`train_manip.make_observe` is cached per method), which the score never reads
    score: Callable = field(compare=False)
    features: Callable  # (rgb uint8, depth uint16 mm, state f32) with any leading dims -> x
    valid: Callable  # (x, state f32) -> bool[..., 90]


def make(name: str, critics=None, critic_params=None, hidden=(500, 500, 500), image_size: int = 16,
         image_channels=(32, 64), image_hidden: int = 512, encoder=None) -> Method:
    """The method by name. VFS needs the critics and their params; VAE / CPC `encoder` = (ImageBaseline,
    its encoder params)."""
    if name not in ALL:
        raise ValueError(f"unknown method {name!r}; allowed: {ALL}")
    if name in ENCODED:
        if encoder is None:
            raise ValueError(f"method {name} needs its trained image encoder (ImageBaseline, params)")
        obj, ep = encoder
        embed = jax.jit(lambda rgb, depth: obj.embed(ep, pool(rgb, depth, obj.size)))
        return Method(name, VectorModel(obj.dim, mskills.N_SKILLS, hidden), squared_distance,
                      lambda rgb, depth, state: embed(rgb, depth), lambda x, state: present_mask(state))
    if name in READS_CRITICS:
        if critics is None:
            raise ValueError(f"method {name} needs the critics and their params")
        values = critics.gated if name == "VFS gated" else critics
        embed = jax.jit(lambda rgb, depth: values(critic_params, CameraObs(rgb, depth)))
        return Method(name, VectorModel(critics.dim, mskills.N_SKILLS, hidden), squared_distance,
                      lambda rgb, depth, state: embed(rgb, depth), lambda x, state: x > VALID)
    if name == "VFS exact":
        return Method(name, VectorModel(mskills.N_SKILLS, mskills.N_SKILLS, hidden), squared_distance,
                      lambda rgb, depth, state: vector_values(jnp.asarray(state)), lambda x, state: x > VALID)
    if name == "Oracle State":
        return Method(name, VectorModel(53, mskills.N_SKILLS, hidden), position_distance,
                      lambda rgb, depth, state: jnp.asarray(state), lambda x, state: present_mask(state))
    return Method(name, ImageModel(image_size, 4, mskills.N_SKILLS, image_channels, image_hidden), squared_distance,
                  lambda rgb, depth, state: pool(rgb, depth, image_size), lambda x, state: present_mask(state))


def scored(method: Method, score: str) -> Method:
    """`method` planning with the score `score` (`SCORES`): "mse" leaves it as it is; "held" (`held_distance`)
    needs x to be skill values (`VALUE_METHODS`)."""
    if score not in SCORES:
        raise ValueError(f"score must be one of {SCORES}, got {score!r}")
    if score == "mse":
        return method
    if method.name not in VALUE_METHODS:
        raise ValueError(f"score {score!r} reads skill values; it applies to {', '.join(VALUE_METHODS)}, "
                         f"not {method.name!r}")
    return dataclasses.replace(method, score=held_distance)


def features_in_batches(method: Method, rgb, depth, state, batch: int = 512) -> np.ndarray:
    """x for a flat batch of observations, `batch` at a time (the critics run on the images)."""
    n = rgb.shape[0]
    return np.concatenate([np.asarray(method.features(rgb[i:i + batch], depth[i:i + batch], state[i:i + batch]))
                           for i in range(0, n, batch)])
