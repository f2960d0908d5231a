"""The manipulation registry and the functional env object returned by `envs.manip.make(name)`."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
from flax import struct

from envs.manip import checks, core, goals, layout, render, skills
from envs.manip.scene import SceneConfig, build


@struct.dataclass
class Obs:
    """The privileged state: object poses (task objects, then distractors), who is on the table, the arm."""

    object_pos: jax.Array  # f32[N, 3]
    object_quat: jax.Array  # f32[N, 4]
    present: jax.Array  # bool[10]
    held: jax.Array  # int32: gripped task object or -1
    tcp_pos: jax.Array  # f32[3]
    joints: jax.Array  # f32[7]

    def vector(self) -> jax.Array:
        """A flat f32 vector of the task objects' state (the 'oracle state' baseline's input)."""
        n = goals.N
        held = jax.nn.one_hot(self.held, n)
        pos = jnp.where(self.present[:, None], self.object_pos[:n], 0.0)
        return jnp.concatenate([pos.ravel(), self.present.astype(jnp.float32), held, self.tcp_pos])


def vector_values(vec: jax.Array, gamma: float = skills.GAMMA) -> jax.Array:
    """f32[..., 90]: the closed-form skill values (`skills.closed_form`) read off `Obs.vector`s (any leading
    dims): what perfect critics would say, for the exact-values ablation of the planner."""
    n = goals.N

    def one(v):
        held = jnp.where(v[4 * n: 5 * n].max() > 0.5, jnp.argmax(v[4 * n: 5 * n]), -1)
        return skills.closed_form(v[: 3 * n].reshape(n, 3)[:, :2], v[3 * n: 4 * n] > 0.5, held, gamma)

    flat = vec.reshape(-1, vec.shape[-1])
    return jax.vmap(one)(flat).reshape(*vec.shape[:-1], skills.N_SKILLS)


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Static task options. Defaults are the paper's O5 task with no distractors."""

    n_on_table: int = 5
    substeps: int = 20  # physics steps (of 10 ms) per control step
    arm_noise: float = 0.0  # uniform noise (rad) on the initial joint angles: the arm-pose distractor
    image_size: int = 64
    scene: SceneConfig = SceneConfig()

    def __post_init__(self):
        checks.int_in("EnvConfig", "n_on_table", self.n_on_table, 2, goals.N)
        checks.int_in("EnvConfig", "substeps", self.substeps, 1, 1000)
        checks.number_in("EnvConfig", "arm_noise", self.arm_noise, 0.0, 0.5, " rad")
        checks.int_in("EnvConfig", "image_size", self.image_size, 8, 256)
        if not isinstance(self.scene, SceneConfig):
            raise ValueError(f"EnvConfig.scene must be a SceneConfig(table_rgba=..., n_distractors=...), "
                             f"got {type(self.scene).__name__} {self.scene!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class Env:
    """A table-top task: pure `reset`, `step` (skill level), `step_control`, `observe`, `render`, goals.

    Hashable by identity, so it can be a static argument of `jax.jit`; all methods jit/vmap.
    """

    name: str
    config: EnvConfig

    num_skills: int = skills.N_SKILLS

    def __post_init__(self):
        object.__setattr__(self, "physics", core.Physics(build(self.config.scene), substeps=self.config.substeps))

    @property
    def model(self) -> mujoco.MjModel:
        return self.physics.model

    @functools.cached_property
    def _rays(self):
        return render.camera_rays(self.model, self.config.image_size)

    def reset(self, key: jax.Array) -> core.State:
        return layout.initial_state(self.physics, key, self.config.n_on_table, self.config.arm_noise)

    def step_control(self, state: core.State, action: jax.Array) -> core.State:
        """One control step: action f32[8] = 7 joint targets + suction command."""
        return core.step(self.physics, state, action)

    def step(self, state: core.State, skill: jax.Array) -> tuple[core.State, skills.SkillInfo]:
        """One MoveANearB skill (id 0..89, `skills.skill_index`); a no-op if A or B is absent."""
        return skills.execute(self.physics, state, skill)

    def random_execution(self, key: jax.Array) -> tuple[core.State, jax.Array, core.State, skills.SkillInfo]:
        """A fresh random scene and one uniformly random valid skill run from it: (start, skill, end, info)."""
        k_reset, k_skill = jax.random.split(key)
        start = self.reset(k_reset)
        skill = skills.random_valid_skill(k_skill, start.present)
        end, info = self.step(start, skill)
        return start, skill, end, info

    def observe(self, state: core.State) -> Obs:
        p, d = self.physics, state.data
        return Obs(object_pos=core.object_pos(p, d), object_quat=core.object_quat(p, d), present=state.present,
                   held=state.held, tcp_pos=core.tcp_pos(p, d), joints=d.qpos[:7])

    def render(self, state: core.State) -> tuple[jax.Array, jax.Array]:
        """RGB uint8[S, S, 3] and depth f32[S, S] from the overhead camera, in JAX."""
        return render.render(self.physics.mx, state.data, self._rays)

    def near(self, state: core.State) -> jax.Array:
        """bool[10, 10] near-relations of the task objects (`goals.NEAR`)."""
        xy = core.object_pos(self.physics, state.data)[: goals.N, :2]
        return goals.near_matrix(xy, state.present)

    def sample_goal(self, key: jax.Array, state: core.State) -> tuple[jax.Array, jax.Array]:
        """A random semantic goal for the objects on the table: (kind, must). `kind` is an int32 index
        into `goals.GOAL_KINDS` ("around", "two_groups", "pairs"); `must` is bool[10, 10], the pairs of
        task objects that must be near each other (`goals.describe(kind, must)` says it in words)."""
        return goals.sample_goal(key, state.present)

    def goal_reached(self, state: core.State, must: jax.Array) -> jax.Array:
        """bool: every near-relation required by `must` holds in `state` (footprint gap < `goals.NEAR`)."""
        xy = core.object_pos(self.physics, state.data)[: goals.N, :2]
        return goals.satisfied(must, xy, state.present)

    def sample_task(self, key: jax.Array) -> tuple[core.State, jax.Array, jax.Array]:
        """A random start-goal configuration: (state, goal kind, must[10, 10])."""
        k1, k2 = jax.random.split(key)
        state = self.reset(k1)
        kind, must = self.sample_goal(k2, state)
        return state, kind, must


_TASKS = {"Tabletop-O5": EnvConfig(n_on_table=5), "Tabletop-O10": EnvConfig(n_on_table=10)}
NAMES = tuple(_TASKS)


def make(name: str, **overrides) -> Env:
    """A task by name; keyword overrides replace EnvConfig fields (scene options via `scene=SceneConfig(...)`)."""
    if name not in _TASKS:
        raise ValueError(f"unknown manipulation task {name!r}; allowed: {', '.join(NAMES)}")
    fields = {f.name for f in dataclasses.fields(EnvConfig)}
    bad = set(overrides) - fields
    if bad:
        raise ValueError(f"unknown EnvConfig field(s) {sorted(bad)}; allowed: {sorted(fields)}")
    return Env(name, dataclasses.replace(_TASKS[name], **overrides))
