"""Run metadata and JSON output shared by the experiment entry points."""

import json
import os
import time

import jax


def meta() -> dict:
    """Where and when a measurement ran: backend, device, versions, date, CPU count."""
    import mujoco

    return {"backend": jax.default_backend(), "device": str(jax.devices()[0]), "jax": jax.__version__,
            "mujoco": mujoco.__version__, "date": time.strftime("%Y-%m-%d"), "cpu_count": os.cpu_count()}


def write_json(path: str | None, payload) -> None:
    """Write `payload` as indented JSON when a path is given."""
    if path:
        with open(path, "w") as f:
            json.dump(payload, f, indent=1)
