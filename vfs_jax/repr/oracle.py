"""The oracle VFS: exact skill values V*_o(s) = gamma ** n read off the observation (params `()`)."""

from dataclasses import dataclass

import jax

from vfs_jax.repr.base import over_leading, zero_loss
from vfs_jax.skills.library import GAMMA, Skill, default_library
from vfs_jax.skills.oracle import exact_values
from vfs_jax.vfs import SkillObs, state_from_obs


@dataclass(frozen=True)
class OracleCritics:
    """Exact critics for a skill library, as an `Embed` over `SkillObs` (any leading dims)."""

    library: tuple[Skill, ...] = default_library()
    gamma: float = GAMMA

    @property
    def dim(self) -> int:
        return len(self.library)

    def init(self, key: jax.Array = None):
        return ()

    def __call__(self, params, obs: SkillObs) -> jax.Array:
        one = lambda o: exact_values(state_from_obs(o), self.library, self.gamma)
        return over_leading(one, obs, 3, lambda o: o.image)

    aux_loss = staticmethod(zero_loss)
