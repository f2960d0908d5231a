"""vfs-jax: Value Function Spaces (Shah et al., ICLR 2022) in JAX.

Skills, representations, learners and planners live here; environments live in the top-level
`envs` package, which this package never reaches into beyond its public API.
"""

__version__ = "0.1.0"
