"""The maze registry and the functional env object returned by `envs.maze.make(name)`."""

import functools
from dataclasses import dataclass
from typing import Callable

import jax
import jax.numpy as jnp

from envs.maze import classic, core, keycorridor, multiroom
from envs.maze import constants as C
from envs.maze.render import render as render_state
from envs.maze.state import State, Timestep


@dataclass(frozen=True)
class Env:
    """A maze task: pure `reset(key) -> State`, `step(state, action) -> Timestep`, `observe`, `render`.

    Every method is a pure function of its arguments (jit/vmap them freely); the object itself only
    carries static configuration and is hashable, so it may be a static argument of `jax.jit`.
    """

    name: str
    minigrid_id: str
    width: int
    height: int
    max_steps: int
    generator: Callable[[jax.Array], State]
    batch_generator: Callable[[jax.Array, int], State] | None = None

    num_actions: int = 7
    plan: str = "goal"  # the subgoal sequence of `bfs.optimal_steps` for this task
    objects: tuple[int, ...] = (C.GOAL,)  # object types (`constants`) the generator can place: a task's skills

    def __post_init__(self):
        if isinstance(self.max_steps, bool) or int(self.max_steps) != self.max_steps or self.max_steps < 1:
            raise ValueError(f"Env.max_steps must be a positive int, got {self.max_steps!r}")

    def reset(self, key: jax.Array) -> State:
        """A new layout with MiniGrid's distribution; its episode budget is this env's `max_steps`
        (so `dataclasses.replace(env, max_steps=n)` takes effect everywhere)."""
        return self.generator(key).replace(max_steps=jnp.int32(self.max_steps))

    def reset_batch(self, key: jax.Array, n: int) -> State:
        """n independent layouts (batched leaves); may be cheaper than `vmap(reset)` (MultiRoom)."""
        if self.batch_generator is not None:
            s = self.batch_generator(key, n)
        else:
            s = jax.vmap(self.generator)(jax.random.split(key, n))
        return s.replace(max_steps=jnp.full((n,), self.max_steps, jnp.int32))

    def step(self, state: State, action: jax.Array) -> Timestep:
        """One MiniGrid step (`core.step`). Inside `jit` the action is cast to int32 (a float truncates
        toward zero, so 1.9 acts as 1, "right") and any value outside 0..6 acts as `done` (only the step
        count advances); the gymnasium front ends reject such actions with a ValueError instead."""
        return core.step(state, action)

    def observe(self, state: State) -> jax.Array:
        return core.observe(state)

    def render(self, state: State, tile_size: int = 32) -> jax.Array:
        return render_state(state, tile_size)

    @property
    def obs_shape(self) -> tuple[int, int, int]:
        return (self.width, self.height, 3)


def _multiroom(name, mg_id, n, size, max_steps=None):
    cfg = dict(min_rooms=n, max_rooms=n, max_size=size, max_steps=max_steps)
    gen = functools.partial(multiroom.generate, **cfg)
    batch = functools.partial(multiroom.generate_batch, **cfg)
    return Env(name, mg_id, 25, 25, max_steps or n * 20, gen, batch, objects=(C.DOOR, C.GOAL))


def _keycorridor(name, mg_id, s, r, goal=False):
    gen = functools.partial(keycorridor.generate, room_size=s, num_rows=r, goal=goal)
    side = (s - 1) * 3 + 1
    return Env(name, mg_id, side, (s - 1) * r + 1, 30 * s * s, gen, plan="key_door_goal" if goal else "key_door_ball",
               objects=(C.DOOR, C.KEY, C.GOAL if goal else C.BALL))


_ENVS = {
    e.name: e
    for e in [
        _multiroom("MultiRoom-N2-S4", "MiniGrid-MultiRoom-N2-S4-v0", 2, 4),
        _multiroom("MultiRoom-N4-S5", "MiniGrid-MultiRoom-N4-S5-v1", 4, 5),
        _multiroom("MultiRoom-N6", "MiniGrid-MultiRoom-N6-v0", 6, 10),
        # the paper's 10-room modification of N2-S4 (no MiniGrid id; `minigrid_id` builds it by kwargs)
        _multiroom("MultiRoom-N10-S4", "", 10, 4),
        _keycorridor("KeyCorridor-S3R3", "MiniGrid-KeyCorridorS3R3-v0", 3, 3),
        _keycorridor("KeyCorridor-S6R3", "MiniGrid-KeyCorridorS6R3-v0", 6, 3),
        # KeyCorridor with the goal square in place of the ball (no MiniGrid id; `make_minigrid` builds
        # the matching subclass, `interop.KeyCorridorGoalEnv`)
        _keycorridor("KeyCorridorGoal-S3R3", "", 3, 3, goal=True),
        _keycorridor("KeyCorridorGoal-S6R3", "", 6, 3, goal=True),
        Env("DoorKey-8x8", "MiniGrid-DoorKey-8x8-v0", 8, 8, 640, functools.partial(classic.doorkey, size=8),
            plan="key_door_goal", objects=(C.DOOR, C.KEY, C.GOAL)),
        Env("FourRooms", "MiniGrid-FourRooms-v0", 19, 19, 100, classic.fourrooms),
    ]
}

NAMES: tuple[str, ...] = tuple(_ENVS)
PAPER_TASKS: tuple[str, ...] = NAMES[:6]  # Table 1's six tasks, MiniGrid's own KeyCorridor (pick up the ball)
GOAL_TASKS: tuple[str, ...] = NAMES[:4] + NAMES[6:8]  # the same six, KeyCorridor ending on the goal square


def make(name: str) -> Env:
    """The env called `name`; raises ValueError listing the valid names otherwise."""
    if name not in _ENVS:
        raise ValueError(f"unknown maze {name!r}; valid names: {', '.join(NAMES)}")
    return _ENVS[name]


def make_minigrid(name: str, **kwargs):
    """The reference `minigrid` env for `name` (needs the optional `minigrid` package)."""
    import gymnasium as gym
    import minigrid  # noqa: F401  (registers the MiniGrid ids)

    env = make(name)
    if name == "MultiRoom-N10-S4":
        from minigrid.envs import MultiRoomEnv

        return MultiRoomEnv(minNumRooms=10, maxNumRooms=10, maxRoomSize=4, **kwargs)
    if name.startswith("KeyCorridorGoal"):
        from envs.maze.interop import keycorridor_goal_class

        s, r = (int(v) for v in name.split("-S")[1].split("R"))
        return keycorridor_goal_class()(room_size=s, num_rows=r, **kwargs)
    return gym.make(env.minigrid_id, **kwargs).unwrapped
