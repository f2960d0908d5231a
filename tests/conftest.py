# Imported before any test module: envs.manip sets XLA:CPU flags that must precede JAX's backend start.
import envs.manip  # noqa: F401
