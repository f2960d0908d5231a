"""Import a live `minigrid` env into a `State` (used by the conformance tests and for migration)."""

import numpy as np

from envs.maze import constants as C
from envs.maze.state import State


def from_minigrid(env) -> State:
    """The `State` of a reset (or stepped) `minigrid` env: grid, agent, carried object, step count.

    Raises ValueError for what a `State` cannot represent: a box holding an object, or an env class
    whose `step` adds rules beyond MiniGrid's base step and KeyCorridor's pickup-the-target rule.
    """
    import jax.numpy as jnp
    from minigrid.core.world_object import Box
    from minigrid.envs import KeyCorridorEnv
    from minigrid.minigrid_env import MiniGridEnv

    env = env.unwrapped
    if not isinstance(env, MiniGridEnv):
        raise ValueError(f"from_minigrid needs a MiniGridEnv, got {type(env).__name__}")
    # minigrid builds an empty `grid` in __init__ and places the agent only in reset()
    if getattr(env, "grid", None) is None or env.agent_pos is None or env.agent_dir is None:
        raise ValueError("from_minigrid: the env has not been reset yet; call env.reset() first")
    is_kc = isinstance(env, KeyCorridorEnv)
    if type(env).step is not MiniGridEnv.step and not is_kc:
        raise ValueError(
            f"from_minigrid: {type(env).__name__} overrides step() with rules a maze State cannot "
            "represent; supported are MiniGridEnv's own step and KeyCorridorEnv's"
        )
    for i in range(env.grid.width):
        for j in range(env.grid.height):
            obj = env.grid.get(i, j)
            if isinstance(obj, Box) and obj.contains is not None:
                raise ValueError(
                    f"from_minigrid: the box at {(i, j)} contains an object; only empty boxes are supported"
                )
    carrying = np.zeros(2, np.uint8)
    if env.carrying is not None:
        if isinstance(env.carrying, Box) and env.carrying.contains is not None:
            raise ValueError("from_minigrid: the carried box contains an object; only empty boxes are supported")
        carrying[:] = (C.OBJECT_TO_IDX[env.carrying.type], C.COLOR_TO_IDX[env.carrying.color])
    target = np.zeros(2, np.uint8)
    if is_kc and env.obj.type != "goal":  # KeyCorridorGoal ends on the goal square, not on a pickup
        target[:] = (C.OBJECT_TO_IDX[env.obj.type], C.COLOR_TO_IDX[env.obj.color])
    return State(
        grid=jnp.asarray(env.grid.encode(), jnp.uint8),
        agent_pos=jnp.asarray(np.asarray(env.agent_pos), jnp.int32),
        agent_dir=jnp.asarray(env.agent_dir, jnp.int32),
        carrying=jnp.asarray(carrying),
        step_count=jnp.asarray(env.step_count, jnp.int32),
        max_steps=jnp.asarray(env.max_steps, jnp.int32),
        target=jnp.asarray(target),
    )


def keycorridor_goal_class():
    """minigrid's `KeyCorridorEnv` with the ball replaced by the goal square (the reference for our
    KeyCorridorGoal tasks): the same random draws, then a `Goal` where the ball was, so reaching it ends
    the episode through MiniGrid's base step and the pickup rule never fires."""
    from minigrid.core.world_object import Goal
    from minigrid.envs import KeyCorridorEnv

    class KeyCorridorGoalEnv(KeyCorridorEnv):
        def _gen_grid(self, width, height):
            super()._gen_grid(width, height)
            pos = tuple(self.obj.cur_pos)
            goal = Goal()
            self.grid.set(*pos, goal)
            goal.init_pos = goal.cur_pos = pos
            self.obj = goal
            self.mission = "get to the green goal square"

    return KeyCorridorGoalEnv
