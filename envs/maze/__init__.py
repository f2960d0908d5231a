"""A pure-JAX, fully observable MiniGrid with MiniGrid's exact semantics and encoding.

    env = envs.maze.make("MultiRoom-N6")
    state = env.reset(key)                 # State pytree, static shapes
    ts = env.step(state, action)           # Timestep(state, reward, terminated, truncated)
    obs = env.observe(ts.state)            # uint8[W, H, 3] == MiniGrid FullyObsWrapper image
    rgb = env.render(ts.state)             # uint8[H*32, W*32, 3], MiniGrid's tiles

Every function is pure and jit/vmap-safe. Actions are MiniGrid's 0..6 (left, right, forward, pickup,
drop, toggle, done); any other value behaves like `done` (only the step count advances) where MiniGrid
would raise. Steps after termination keep MiniGrid's rules; use `AutoReset` for batched rollouts.
`from_minigrid(env)` imports a live `minigrid` env's layout into a `State`. Importing this package
registers the gymnasium ids `VFS/<name>-v0` (single env and `gymnasium.make_vec`).
"""

from envs.maze.autoreset import AutoReset, AutoResetState, AutoResetTimestep
from envs.maze.core import observe, step
from envs.maze.env import GOAL_TASKS, NAMES, PAPER_TASKS, Env, make, make_minigrid
from envs.maze.gym import MazeGymEnv, MazeVectorEnv
from envs.maze.interop import from_minigrid
from envs.maze.state import State, Timestep

__all__ = [
    "AutoReset", "AutoResetState", "AutoResetTimestep", "Env", "GOAL_TASKS", "MazeGymEnv", "MazeVectorEnv", "NAMES",
    "PAPER_TASKS", "State", "Timestep", "from_minigrid", "make", "make_minigrid", "observe", "step",
]
