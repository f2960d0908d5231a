"""Maze skills: the 13-skill library, exact oracle values, oracle policies and the SMDP executor."""

from vfs_jax.skills.executor import Policy, SkillResult, execute, execute_batch, initiation, present
from vfs_jax.skills.library import GAMMA, TAU, Skill, available, default_library, index
from vfs_jax.skills.oracle import OraclePolicy, exact_values

__all__ = [
    "GAMMA", "TAU", "OraclePolicy", "Policy", "Skill", "SkillResult", "available", "default_library", "exact_values",
    "execute", "execute_batch", "index", "initiation", "present",
]
