"""Value Function Spaces: Z(s) = [V_o1(s), ..., V_ok(s)], the stacked skill critics (paper §4).

Critics read a `SkillObs`: MiniGrid's full observation image plus the carried object, which the
image does not show (MiniGrid draws the agent over its cell). `OracleCritics` gives the exact values
(`vfs_jax.skills.exact_values`); learned critics are any callable with the same signature.
"""

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from envs.maze import constants as C
from envs.maze.core import observe
from envs.maze.state import State
from vfs_jax.skills.library import GAMMA, Skill, default_library
from vfs_jax.skills.oracle import exact_values


@struct.dataclass
class SkillObs:
    image: jax.Array  # uint8[W, H, 3], FullyObsWrapper's image
    carrying: jax.Array  # uint8[2], (type, colour); type 0 = nothing


def skill_obs(state: State) -> SkillObs:
    """What a skill critic sees of a state."""
    return SkillObs(image=observe(state), carrying=state.carrying)


def state_from_obs(obs: SkillObs) -> State:
    """The state an observation shows. The cell under the agent is hidden by the image; it is taken
    to be empty (exact unless the agent stands in a doorway or on the goal)."""
    img = obs.image
    is_agent = img[..., 0] == C.AGENT
    flat = jnp.argmax(is_agent.reshape(-1))
    pos = jnp.stack([flat // img.shape[1], flat % img.shape[1]]).astype(jnp.int32)
    agent_dir = img[pos[0], pos[1], 2].astype(jnp.int32)
    grid = jnp.where(is_agent[..., None], jnp.array([C.EMPTY, 0, 0], jnp.uint8), img)
    return State(grid=grid, agent_pos=pos, agent_dir=agent_dir, carrying=obs.carrying,
                 step_count=jnp.int32(0), max_steps=jnp.int32(1), target=jnp.zeros(2, jnp.uint8))


@dataclass(frozen=True)
class OracleCritics:
    """Exact critics V*_o(s) = gamma ** n for a skill library (the "oracle VFS")."""

    library: tuple[Skill, ...] = default_library()
    gamma: float = GAMMA

    def __call__(self, obs: SkillObs) -> jax.Array:
        return exact_values(state_from_obs(obs), self.library, self.gamma)


@functools.partial(jax.jit, static_argnums=0)
def vfs(critics, obs: SkillObs) -> jax.Array:
    """float32[..., k]: the VFS embedding of one observation or a batch (any leading dims)."""
    batch = obs.image.shape[:-3]
    flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[len(batch):]), obs)
    z = jax.vmap(critics)(flat)
    return z.reshape(batch + z.shape[-1:]).astype(jnp.float32)
