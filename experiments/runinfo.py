"""Run metadata and JSON output shared by the experiment entry points."""

import functools
import importlib.metadata as md
import json
import os
import pathlib
import platform
import subprocess
import time

import jax


@functools.cache
def commit() -> str:
    """The code's git commit (`VFS_COMMIT` where the tree travelled without .git), "+dirty" if changed. Read
    once, when this module is imported: a run that lasts hours records the commit it started on, not the one
    the checkout moved to meanwhile (session 30's O10 table named a later commit)."""
    if os.environ.get("VFS_COMMIT"):
        return os.environ["VFS_COMMIT"]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True)
        return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _version(pkg: str) -> str | None:
    """The installed version of `pkg`, None where it is not installed."""
    try:
        return md.version(pkg)
    except md.PackageNotFoundError:
        return None


def versions(*packages: str) -> dict:
    """Python's version and each package's installed version (None where it is not installed)."""
    return {"python": platform.python_version(), **{pkg: _version(pkg) for pkg in packages}}


def cpu_model() -> str:
    """The host CPU's model name and whether it has AVX-512: XLA:CPU compiles for the host, so float rounding
    (and so a trained network) can differ between CPU types with the same seed and code."""
    try:
        info = pathlib.Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or "unknown"
    lines = info.splitlines()
    name = next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")), "unknown")
    flags = next((ln for ln in lines if ln.startswith("flags")), "")
    return f"{name} ({'avx512' if 'avx512f' in flags else 'no avx512'})"


def meta(*packages: str) -> dict:
    """Where and when a measurement ran: backend, device (and its kind), jax/mujoco and `packages`' versions,
    commit, date, CPU count and model."""
    dev = jax.devices()[0]
    return {"backend": jax.default_backend(), "device": str(dev), "device_kind": dev.device_kind,
            "jax": jax.__version__, "mujoco": _version("mujoco"), "commit": commit(),
            "date": time.strftime("%Y-%m-%d"), "cpu_count": os.cpu_count(), "cpu_model": cpu_model(),
            "versions": versions(*packages)}


def device_label(meta: dict) -> str:
    """How a table names its device: the accelerator's kind, or on the CPU its model and core count (a CPU's
    kind is only "cpu"); falls back to the kind for records written before `cpu_model` was kept."""
    if meta.get("backend") == "cpu" and meta.get("cpu_model"):
        return f"cpu, {meta.get('cpu_count')} cores {meta['cpu_model']}"
    return f"{meta.get('backend')} {meta.get('device_kind')}"


def write_json(path: str | None, payload) -> None:
    """Write `payload` as indented JSON when a path is given."""
    if path:
        with open(path, "w") as f:
            json.dump(payload, f, indent=1)


def paper_tables() -> dict:
    """The project's copy of the paper's numbers (`results/paper_tables.json`)."""
    return json.loads((pathlib.Path(__file__).resolve().parents[1] / "results" / "paper_tables.json").read_text())


def paper_table(name: str) -> dict:
    """One table of `paper_tables()`; a KeyError naming the tables there."""
    tables = paper_tables()
    if name not in tables:
        raise KeyError(f"no table {name!r} in results/paper_tables.json; it has {sorted(tables)}")
    return tables[name]


commit()  # at import: the code this process runs
