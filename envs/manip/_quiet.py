"""Silence mujoco.mjx's "Failed to import warp" prints (a `print` in its Warp module, not a log record).

Only where the Warp package is absent, i.e. the user has not installed (asked for) the Warp backend;
anything else the import prints is passed through.
"""

import contextlib
import importlib.util
import io
import sys

_NOISE = ("Failed to import warp:", "Failed to import mujoco_warp:")


def quiet_warp_import() -> None:
    if "mujoco.mjx" in sys.modules or importlib.util.find_spec("warp") is not None:
        return
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        import mujoco.mjx  # noqa: F401
    rest = [line for line in buf.getvalue().splitlines() if not line.startswith(_NOISE)]
    if rest:
        print("\n".join(rest))
