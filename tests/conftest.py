import os
import tempfile

# Headless offscreen rendering for mujoco.Renderer; read when mujoco is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

# The suite is compile-bound on the CPU (tiny configs of large programs), so its XLA:CPU compiles skip
# LLVM's expensive passes (measured: a maze DDQN chunk compiles in ~27 s instead of ~40 s; the A2C test
# 77 s instead of 120 s). Level 0 is faster still but produced a NaN in the A2C test that level 1 and 2 do
# not, so it is not used. Set here, before JAX's backend starts; VFS_TEST_XLA_OPT=0 turns it off.
TEST_XLA_FLAGS = "--xla_backend_optimization_level=1 --xla_llvm_disable_expensive_passes=true"
if os.environ.get("VFS_TEST_XLA_OPT", "1") != "0" and "xla_backend_optimization_level" not in os.environ.get(
        "XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + TEST_XLA_FLAGS).strip()

import jax  # noqa: E402

# Imported before any test module: envs.manip sets XLA:CPU flags that must precede JAX's backend start.
import envs.manip  # noqa: E402, F401

# Many tests compile the same programs (an env's reset, a smoke trainer): a persistent compilation cache
# shared by the xdist workers of one run lets the second compile read the first. A fresh folder per run,
# so local timings stay what a clean CI clone sees.
_run = os.environ.get("PYTEST_XDIST_TESTRUNUID", str(os.getpid()))
jax.config.update("jax_compilation_cache_dir", os.path.join(tempfile.gettempdir(), f"vfs-jax-test-cache-{_run}"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
