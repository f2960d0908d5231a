"""Batched MJX table-top manipulation (paper §6): an arm with a suction cup, ten objects, MoveANearB skills.

    env = envs.manip.make("Tabletop-O5")
    state = env.reset(key)                       # State pytree (mjx.Data inside), static shapes
    state = env.step_control(state, action)      # 7 joint targets + suction, `substeps` physics steps
    state, info = env.step(state, skill)         # one MoveANearB skill (0..89), a fixed control budget
    obs = env.observe(state)                     # privileged state; env.render(state) -> RGB-D image

Importing this package turns off XLA:CPU's new fusion emitters (XLA_FLAGS) unless set otherwise: with
them, MJX kinematics of the 7-link chain ran 20x slower on the CPU (measured, jax 0.10.2). Not where a
GPU plugin of jax is installed: the CPU backend is not the one that runs MJX there, and an XLA that no
longer knows the flag would abort the process.
"""

import importlib.metadata as _md
import os


def _gpu_jax() -> bool:
    """True where a CUDA or ROCm plugin of jax is installed."""
    names = ((d.metadata["Name"] or "").lower().replace("_", "-") for d in _md.distributions())
    return any(n.startswith(("jax-cuda", "jax-rocm", "jaxlib-cuda")) for n in names)


if "xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", "") and not _gpu_jax():
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_use_fusion_emitters=false").strip()

from envs.manip._quiet import quiet_warp_import  # noqa: E402

quiet_warp_import()

from envs.manip.core import State  # noqa: E402
from envs.manip.env import NAMES, Env, EnvConfig, Obs, make  # noqa: E402
from envs.manip.goals import GOAL_KINDS, describe  # noqa: E402
from envs.manip.objects import NAMES as OBJECT_NAMES  # noqa: E402
from envs.manip.objects import OBJECTS, object_index  # noqa: E402
from envs.manip.scene import SceneConfig  # noqa: E402
from envs.manip.skills import N_SKILLS, SkillInfo, skill_index, skill_name, skill_objects  # noqa: E402

__all__ = [
    "Env", "EnvConfig", "GOAL_KINDS", "N_SKILLS", "NAMES", "OBJECTS", "OBJECT_NAMES", "Obs", "SceneConfig", "SkillInfo",
    "State", "describe", "make", "object_index", "skill_index", "skill_name", "skill_objects",
]
from envs.manip.gym import ManipGymEnv  # noqa: E402,F401
