"""gymnasium front ends: `VFS/<name>-v0` as a numpy single env and a device-resident vector env."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from envs.maze.autoreset import AutoReset
from envs.maze.env import NAMES, make


class MazeGymEnv(gymnasium.Env):
    """One maze with numpy observations (MiniGrid's FullyObsWrapper image) and `rgb_array` rendering."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, name: str, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.maze = make(name)
        self.render_mode = render_mode
        self.observation_space = spaces.Box(0, 255, self.maze.obs_shape, np.uint8)
        self.action_space = spaces.Discrete(self.maze.num_actions)
        self._reset = jax.jit(self.maze.reset)
        self._step = jax.jit(lambda s, a: (lambda ts: (ts, self.maze.observe(ts.state)))(self.maze.step(s, a)))
        self._observe = jax.jit(self.maze.observe)
        self._render = jax.jit(self.maze.render)
        self._state = None

    def reset(self, *, seed: int | None = None, options=None):
        super().reset(seed=seed)
        key = jax.random.PRNGKey(int(self.np_random.integers(2**31 - 1)))
        self._state = self._reset(key)
        return np.asarray(self._observe(self._state)), {}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an int in [0, {self.maze.num_actions}), got {action!r}")
        ts, obs = self._step(self._state, jnp.int32(action))
        self._state = ts.state
        return np.asarray(obs), float(ts.reward), bool(ts.terminated), bool(ts.truncated), {}

    def render(self):
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        return np.asarray(self._render(self._state))


class MazeVectorEnv(gymnasium.vector.VectorEnv):
    """`num_envs` mazes stepped by one compiled call; observations, rewards and flags stay jax arrays
    on the device. Finished envs restart in the same step (`AutoReset`, pool mode)."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, name: str, num_envs: int, pool_size: int = 1024, refresh: int = 8, **_):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.maze = make(name)
        self.num_envs = num_envs
        self.single_observation_space = spaces.Box(0, 255, self.maze.obs_shape, np.uint8)
        self.single_action_space = spaces.Discrete(self.maze.num_actions)
        self.observation_space = spaces.Box(0, 255, (num_envs, *self.maze.obs_shape), np.uint8)
        self.action_space = spaces.MultiDiscrete(np.full(num_envs, self.maze.num_actions))
        self._ar = AutoReset(self.maze, "pool", pool_size, min(refresh, pool_size))
        obs = jax.vmap(self.maze.observe)
        self._reset = jax.jit(lambda k: (lambda s: (s, obs(s.env_state)))(self._ar.reset(k, num_envs)))
        self._step = jax.jit(lambda s, a: (lambda r: (r[0], obs(r[0].env_state), r[1]))(self._ar.step(s, a)))
        self._state = None
        self._key = jax.random.PRNGKey(0)

    def reset(self, *, seed: int | None = None, options=None):
        if seed is not None:
            self._key = jax.random.PRNGKey(seed)
        self._key, sub = jax.random.split(self._key)
        self._state, obs = self._reset(sub)
        return obs, {}

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        self._state, obs, ts = self._step(self._state, jnp.asarray(actions, jnp.int32))
        return obs, ts.reward, ts.terminated, ts.truncated, {}


def register_all() -> None:
    """Register `VFS/<name>-v0` for every maze (idempotent)."""
    for name in NAMES:
        env_id = f"VFS/{name}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="envs.maze.gym:MazeGymEnv",
                vector_entry_point="envs.maze.gym:MazeVectorEnv",
                kwargs={"name": name},
            )


register_all()
