"""gymnasium front ends: `VFS/<name>-v0` as a numpy single env and a vector env (numpy by default).

`gymnasium.make("envs.maze:VFS/MultiRoom-N6-v0")` imports this package (and so registers the ids)
before making the env; after `import envs.maze` the plain id works.
"""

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

    def __init__(self, name: str, render_mode: str | None = None, registered_name: str | None = None):
        _check_name(name, registered_name)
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
        """A new layout (MiniGrid's distribution; `seed` seeds gymnasium's generator) -> (obs, {})."""
        super().reset(seed=seed)
        key = jax.random.PRNGKey(int(self.np_random.integers(2**31 - 1)))
        self._state = self._reset(key)
        return np.asarray(self._observe(self._state)), {}

    def step(self, action):
        """One MiniGrid action (an int in 0..6) -> (obs, reward, terminated, truncated, {})."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if isinstance(action, (bool, np.bool_)) or not self.action_space.contains(action):
            raise ValueError(f"action must be an int in [0, {self.maze.num_actions}), got {action!r}")
        ts, obs = self._step(self._state, jnp.int32(action))
        self._state = ts.state
        return np.asarray(obs), float(ts.reward), bool(ts.terminated), bool(ts.truncated), {}

    def render(self):
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        return np.asarray(self._render(self._state))


class MazeVectorEnv(gymnasium.vector.VectorEnv):
    """`num_envs` mazes stepped by one compiled call. Finished envs restart in the same step
    (`AutoResetMode.SAME_STEP`, through `AutoReset`'s layout pool) and, as gymnasium's `SyncVectorEnv`
    does in that mode, `info` then carries `final_obs` (an object array, None where no episode ended),
    `final_info` and their masks `_final_obs` / `_final_info`. Observations, rewards and flags are
    numpy arrays, so gymnasium's vector wrappers work; `device_arrays=True` keeps them as jax arrays on
    the device instead (for JAX users; `final_obs` is then one batched jax array, valid where `_final_obs`)."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, name: str, num_envs: int, pool_size: int | None = None, refresh: int | None = None,
                 device_arrays: bool = False, registered_name: str | None = None, render_mode: str | None = None):
        _check_name(name, registered_name)
        if isinstance(num_envs, bool) or int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError(f"the maze vector env has no render modes; render_mode must be None, got {render_mode!r}")
        self.maze = make(name)
        self.num_envs = int(num_envs)
        self.device_arrays = bool(device_arrays)
        self.single_observation_space = spaces.Box(0, 255, self.maze.obs_shape, np.uint8)
        self.single_action_space = spaces.Discrete(self.maze.num_actions)
        self.observation_space = spaces.Box(0, 255, (self.num_envs, *self.maze.obs_shape), np.uint8)
        self.action_space = spaces.MultiDiscrete(np.full(self.num_envs, self.maze.num_actions))
        if pool_size is None and refresh is None:
            self._ar = AutoReset.for_batch(self.maze, self.num_envs)
        else:
            pool_size = pool_size or 1024
            self._ar = AutoReset(self.maze, "pool", pool_size, min(refresh or 8, pool_size))
        obs = jax.vmap(self.maze.observe)
        self._reset = jax.jit(lambda k: (lambda s: (s, obs(s.env_state)))(self._ar.reset(k, self.num_envs)))
        self._step = jax.jit(lambda s, a: (lambda r: (r[0], obs(r[0].env_state), r[1], obs(r[1].final_state)))(
            self._ar.step(s, a)))
        self._state = None
        self._key = jax.random.PRNGKey(0)

    def _out(self, x):
        return x if self.device_arrays else np.array(x)  # a writable copy: wrappers edit arrays in place

    def reset(self, *, seed: int | None = None, options=None):
        if seed is not None:
            self._key = jax.random.PRNGKey(seed)
        self._key, sub = jax.random.split(self._key)
        self._state, obs = self._reset(sub)
        return self._out(obs), {}

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) or not self.action_space.contains(a):
            raise ValueError(f"actions must be {self.num_envs} ints in [0, {self.maze.num_actions}) "
                             f"(shape ({self.num_envs},), an integer dtype), got {a.dtype} {a.shape}: {a!r}")
        self._state, obs, ts, final_obs = self._step(self._state, jnp.asarray(a, jnp.int32))
        done = np.asarray(ts.done)
        info = {}
        if done.any():
            if self.device_arrays:
                info = {"final_obs": final_obs, "_final_obs": done, "final_info": {}, "_final_info": done}
            else:
                final_obs = np.array(final_obs)
                for i in np.flatnonzero(done):  # exactly SyncVectorEnv's SAME_STEP bookkeeping
                    info = self._add_info(info, {"final_obs": final_obs[i], "final_info": {}}, i)
        return self._out(obs), self._out(ts.reward), self._out(ts.terminated), self._out(ts.truncated), info


def _check_name(name, registered_name):
    if registered_name is not None and name != registered_name:
        raise ValueError(f"VFS/{registered_name}-v0 builds {registered_name}; do not pass name={name!r} "
                         f"(use gymnasium.make('VFS/{name}-v0') for that maze)")


def register_all() -> None:
    """Register `VFS/<name>-v0` for every maze (idempotent)."""
    for name in NAMES:
        env_id = f"VFS/{name}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="envs.maze.gym:MazeGymEnv",
                vector_entry_point="envs.maze.gym:MazeVectorEnv",
                kwargs={"name": name, "registered_name": name},
            )


register_all()
