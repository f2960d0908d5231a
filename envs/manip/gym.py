"""gymnasium front end: `VFS/Tabletop-O5-v0` / `-O10-v0`, one skill per step, a random semantic goal.

Observation: {"image": uint8[S, S, 3] from the JAX camera, "state": the privileged vector}. Action: a
skill id in [0, 90). Reward 1 and `terminated` when the goal's near-relations all hold; `truncated`
after `horizon` skills (the paper's H: 7 for O5, 15 for O10).
"""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from envs.manip import goals
from envs.manip.env import NAMES, make
from envs.manip.skills import FAILURES, value

HORIZON = {"Tabletop-O5": 7, "Tabletop-O10": 15}


BACKENDS = ("c", "mjx")


class ManipGymEnv(gymnasium.Env):
    """One table-top task as a gymnasium env over skills: each `step` runs one MoveANearB skill, on C MuJoCo
    (`backend="c"`, `cskill.CSkillStep`, the default on a CPU host) or as one jitted MJX call ("mjx", the
    default on an accelerator; its first step compiles for ~1 min on a 2-core CPU). Observations are numpy
    (`image` from the JAX camera, `state` the privileged vector). `horizon` overrides the skill budget
    (default the paper's H)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, name: str, render_mode: str | None = None, horizon: int | None = None,
                 backend: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        backend = backend or ("c" if jax.default_backend() == "cpu" else "mjx")
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.backend = backend
        self.task = make(name)
        self.render_mode = render_mode
        self.horizon = horizon or HORIZON[name]
        s = self.task.config.image_size
        dim = goals.N * 3 + goals.N * 2 + 3
        self.observation_space = spaces.Dict({
            "image": spaces.Box(0, 255, (s, s, 3), np.uint8),
            "state": spaces.Box(-np.inf, np.inf, (dim,), np.float32),
        })
        self.action_space = spaces.Discrete(self.task.num_skills)
        task = self.task

        def obs(state):
            return {"image": task.render(state)[0], "state": task.observe(state).vector()}

        def step(state, must, skill):
            state, info = task.step(state, skill)
            return state, obs(state), task.goal_reached(state, must), info

        self._reset = jax.jit(lambda k: (lambda t: (t, obs(t[0])))(task.sample_task(k)))
        self._step = jax.jit(step) if backend == "mjx" else self._c_step(obs)
        self._render = jax.jit(lambda state: task.render(state)[0])
        self._state = self._must = None
        self._t = 0

    def _c_step(self, obs):
        """`step(state, must, skill)` with the skill's physics on C MuJoCo (one thread) and the camera and
        goal test jitted."""
        from envs.manip.cskill import CSkillStep

        cstep, task = CSkillStep(self.task, threads=1), self.task
        after = jax.jit(lambda state, must: (obs(state), task.goal_reached(state, must)))

        def step(state, must, skill):
            end, info = cstep(jax.tree.map(lambda x: x[None], state), skill[None])
            end, info = jax.tree.map(lambda x: x[0], (end, info))
            return (end, *after(end, must), info)

        return step

    def reset(self, *, seed: int | None = None, options=None):
        """A random scene and semantic goal -> (obs, {"goal": the goal in words})."""
        super().reset(seed=seed)
        key = jax.random.PRNGKey(int(self.np_random.integers(2**31 - 1)))
        (self._state, kind, self._must), obs = self._reset(key)
        self._t = 0
        return jax.tree.map(np.asarray, obs), {"goal": goals.describe(int(kind), np.asarray(self._must))}

    def step(self, action):
        """Run skill `action` (an int in [0, 90)) -> (obs, reward, terminated, truncated, info): reward 1
        and terminated once the goal holds, truncated after `horizon` skills; info has the skill's
        success, its failure cause, its control steps and its value gamma ** T * 1{success}."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if isinstance(action, (bool, np.bool_)) or not self.action_space.contains(action):
            raise ValueError(f"action must be an int in [0, {self.task.num_skills}), got {action!r}")
        self._state, obs, reached, info = self._step(self._state, self._must, jnp.int32(action))
        self._t += 1
        done = bool(reached)
        info = {"skill_success": bool(info.success), "failure": FAILURES[int(info.failure)],
                "control_steps": int(info.steps), "skill_value": float(value(info))}
        return jax.tree.map(np.asarray, obs), float(done), done, self._t >= self.horizon and not done, info

    def render(self):
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        return np.asarray(self._render(self._state))


def register_all() -> None:
    for name in NAMES:
        env_id = f"VFS/{name}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="envs.manip.gym:ManipGymEnv", kwargs={"name": name})


register_all()
