"""Representations: everything a learner embeds observations with, behind `embed(params, obs)`."""

from vfs_jax.repr.base import Embed, Params, over_leading
from vfs_jax.repr.oracle import OracleCritics

__all__ = ["Embed", "OracleCritics", "Params", "over_leading"]
