"""Value Function Spaces: Z(s) = [V_o1(s), ..., V_ok(s)], the stacked skill critics (paper §4).

Critics read a `SkillObs`: MiniGrid's full observation image plus the carried object, which the
image does not show (MiniGrid draws the agent over its cell). Any `vfs_jax.repr.Embed` maps it to Z:
`OracleCritics` gives the exact values, learned critics the same signature with trained params.
"""

import functools

import jax
import jax.numpy as jnp
from flax import struct

from envs.maze import constants as C
from envs.maze.core import observe
from envs.maze.state import State


@struct.dataclass
class SkillObs:
    image: jax.Array  # uint8[..., W, H, 3], FullyObsWrapper's image
    carrying: jax.Array  # uint8[..., 2], (type, colour); type 0 = nothing


def skill_obs(state: State) -> SkillObs:
    """What a skill critic sees of a state (or of a batch of states, any leading dims)."""
    batch = state.grid.shape[:-3]
    obs = observe
    for _ in batch:
        obs = jax.vmap(obs)
    return SkillObs(image=obs(state), carrying=state.carrying)


def state_from_obs(obs: SkillObs) -> State:
    """The state one observation shows. The cell under the agent is hidden by the image; it is taken
    to be empty (exact unless the agent stands in a doorway or on the goal)."""
    img = obs.image
    is_agent = img[..., 0] == C.AGENT
    flat = jnp.argmax(is_agent.reshape(-1))
    pos = jnp.stack([flat // img.shape[1], flat % img.shape[1]]).astype(jnp.int32)
    agent_dir = img[pos[0], pos[1], 2].astype(jnp.int32)
    grid = jnp.where(is_agent[..., None], jnp.array([C.EMPTY, 0, 0], jnp.uint8), img)
    return State(grid=grid, agent_pos=pos, agent_dir=agent_dir, carrying=obs.carrying,
                 step_count=jnp.int32(0), max_steps=jnp.int32(1), target=jnp.zeros(2, jnp.uint8))


@functools.partial(jax.jit, static_argnums=0)
def vfs(embed, obs, params=()) -> jax.Array:
    """float32[..., k]: the VFS embedding `embed(params, obs)` of one observation or a batch. `embed` is
    static (hashable); its parameters travel as the pytree `params`."""
    return embed(params, obs).astype(jnp.float32)
