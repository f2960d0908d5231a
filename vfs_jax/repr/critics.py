"""Learned critics: V_o(s) for every skill of the library from the observation, an `Embed` (paper §3-4).

One network (`vfs_jax.nets.PoseMaps`, one head per skill) predicts, per pose, whether each skill's goal
holds (`achieved`), whether its final action would succeed (`launch`) and whether a forward move is
possible; value iteration with the skill's tau rounds (0 for a skill that acts from where it stands)
gives V_o = gamma ** n, read at the agent's pose. Trained by policy evaluation of each skill's own
deterministic policy (`vfs_jax.rl.policy_eval`), so the targets are exact returns.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from envs.maze import constants as C
from vfs_jax.nets import PoseMaps, agent_pose, blank_agent, value_iteration
from vfs_jax.repr.base import over_leading, zero_loss
from vfs_jax.skills.library import GAMMA, Skill, default_library
from vfs_jax.skills.oracle import library_arrays
from vfs_jax.vfs import SkillObs


def thresholds(gamma: float, tau: int) -> tuple[float, float]:
    """(lo, hi) of the three-way reading of a value: achieved (V >= hi), runnable (lo < V < hi), not
    runnable (V <= lo). Midpoints between the exact values' classes: 1 vs gamma, gamma ** tau vs 0."""
    return gamma ** tau / 2, (1 + gamma) / 2


def classify(v, lo, hi):
    """int: 2 achieved, 1 runnable, 0 not runnable."""
    return jnp.where(v >= hi, 2, jnp.where(v > lo, 1, 0))


@dataclass(frozen=True)
class LearnedCritics:
    """Critics for every skill of `library` as an `Embed` over `SkillObs` (any leading dims, any grid)."""

    library: tuple[Skill, ...] = default_library()
    gamma: float = GAMMA
    features: int = 16
    hidden: int = 32

    @property
    def dim(self) -> int:
        return len(self.library)

    @property
    def module(self) -> PoseMaps:
        return PoseMaps(n_heads=self.dim, features=self.features, hidden=self.hidden)

    @property
    def rounds(self) -> np.ndarray:
        """Value-iteration rounds per skill: tau minus its final action for walking skills, 0 otherwise."""
        p = library_arrays(self.library)
        return np.where(p["navigates"], p["tau"] - (p["final"] >= 0), 0).astype(np.int32)

    @property
    def thresholds(self) -> tuple[float, float]:
        return thresholds(self.gamma, int(max(s.tau for s in self.library)))

    def init(self, key: jax.Array):
        img = jnp.zeros((7, 7, 3), jnp.uint8).at[..., 0].set(C.EMPTY)
        return self.module.init(key, img, jnp.zeros(2, jnp.uint8))

    def value_maps(self, params, obs: SkillObs, with_logits: bool = False):
        """float32[W, H, 4, k]: every skill's value at every pose of one observation (and, with
        `with_logits`, the per-pose (achieved, launch, passable) logits [W, H, 4, k, 3])."""
        logit = self.module.apply(params, blank_agent(obs.image), obs.carrying)  # [W, H, 4, k, 3]
        a, l, p = (jax.nn.sigmoid(jnp.moveaxis(logit[..., i], -1, 0)) for i in range(3))  # [k, W, H, 4]
        limit = jnp.asarray(self.rounds)[:, None, None, None]
        v, _ = value_iteration(a, l, p, self.gamma, int(self.rounds.max()), limit)
        v = jnp.moveaxis(v, 0, -1)
        return (v, logit) if with_logits else v

    def _one(self, params, obs: SkillObs) -> jax.Array:
        x, y, d = agent_pose(obs.image)
        return self.value_maps(params, obs)[x, y, d]

    def __call__(self, params, obs: SkillObs) -> jax.Array:
        return over_leading(lambda o: self._one(params, o), obs, 3, lambda o: o.image)

    aux_loss = staticmethod(zero_loss)
