import os

# Headless offscreen rendering for mujoco.Renderer; read when mujoco is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

# Imported before any test module: envs.manip sets XLA:CPU flags that must precede JAX's backend start.
import envs.manip  # noqa: E402, F401
