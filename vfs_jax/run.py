"""The host side every training entry point shares: an output folder bound to one config, chunked
calls of a jitted step with a tqdm bar, orbax checkpoints after each chunk (resume continues exactly),
a stop with a clear error on a non-finite loss, and atomic JSON writes.

    run = Run(out_dir, config_dict)               # refuses a folder holding another config's checkpoint
    state, history = run.resume(init_fn)         # latest checkpoint, or init_fn() when there is none
    for chunk in run.chunks(n_chunks, start=len(history)):
        state, metrics = step(state)
        run.check_finite(metrics, chunk)         # raises before anything is saved
        history.append(...); run.save(chunk + 1, state, history)
"""

import concurrent.futures
import json
import os
import pathlib
import sys
import tempfile
import time

import jax
import numpy as np
import orbax.checkpoint as ocp
from tqdm import tqdm


def write_json(path, payload) -> None:
    """Write JSON atomically (a temp file renamed over the target), so a crash never leaves half a file."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(payload, f, indent=1, default=_jsonable)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def _jsonable(x):
    if isinstance(x, (np.generic, np.ndarray)) or hasattr(x, "__array__"):
        return np.asarray(x).tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


_COMPILER = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="compile-ahead")


class Ahead:
    """A jitted function compiled in a background thread for abstract arguments (`jax.ShapeDtypeStruct`
    pytrees, e.g. from `jax.eval_shape`), so its compile overlaps the work before its first call (XLA
    compiles outside the GIL; one background thread, so compiles queue in the order asked). Calling it
    waits for that compile and runs the executable; arguments of other shapes, or a failed compile, fall
    back to the jitted function. Why: a smoke run is compile-bound, its phases' programs compiled one after
    another on one of the two cores."""

    def __init__(self, jitted, *abstract):
        self.jitted = jitted
        self._future = _COMPILER.submit(lambda: jitted.lower(*abstract).compile())

    def __call__(self, *args):
        try:
            exe = self._future.result()
        except Exception as e:  # a compile that fails here fails again, with its real error, in the jit
            print(f"compile ahead failed ({type(e).__name__}); compiling on first call", file=sys.stderr)
            return self.jitted(*args)
        try:
            return exe(*args)
        except TypeError:  # other shapes or dtypes than compiled for
            return self.jitted(*args)


class CorruptCheckpoint(RuntimeError):
    pass


def _with_defaults(old: dict, defaults: dict) -> dict:
    """`old` with the keys it lacks taken from `defaults` (nested dicts alike): a field added to a config after
    a run was written holds its default there."""
    out = dict(old)
    for k, v in defaults.items():
        if k not in out:
            out[k] = v
        elif isinstance(v, dict) and isinstance(out[k], dict):
            out[k] = _with_defaults(out[k], v)
    return out


class Run:
    def __init__(self, out_dir, config: dict, keep: int = 2, defaults: dict | None = None):
        """`defaults`: values of config keys (nested) that a stored config.json written before they existed
        is taken to hold, so adding a field with its old behaviour as default does not orphan earlier runs."""
        self.dir = pathlib.Path(out_dir).resolve()
        self.dir.mkdir(parents=True, exist_ok=True)
        self.config = json.loads(json.dumps(config, default=_jsonable))
        cfg_path = self.dir / "config.json"
        if cfg_path.exists():
            old = json.loads(cfg_path.read_text())
            if defaults:
                old = _with_defaults(old, json.loads(json.dumps(defaults, default=_jsonable)))
            if old != self.config:
                diff = sorted(k for k in set(old) | set(self.config) if old.get(k) != self.config.get(k))
                raise ValueError(f"{self.dir} holds a run of a different config (differs in {diff}); "
                                 "choose another --out or delete that folder")
        else:
            write_json(cfg_path, self.config)
        self.ckpt = ocp.CheckpointManager(self.dir / "checkpoints",
                                          options=ocp.CheckpointManagerOptions(max_to_keep=keep, create=True))

    def latest(self) -> int | None:
        return self.ckpt.latest_step()

    def resume(self, init_fn):
        """(state, history): from the latest checkpoint, or (init_fn(), []) when there is none."""
        fresh = init_fn()
        step = self.latest()
        if step is None:
            return fresh, []
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, fresh)
        try:
            state = self.ckpt.restore(step, args=ocp.args.StandardRestore(abstract))
        except Exception as e:  # orbax raises several types for a damaged or foreign checkpoint
            raise CorruptCheckpoint(
                f"checkpoint {self.dir / 'checkpoints' / str(step)} cannot be restored ({type(e).__name__}: {e}); "
                "it is left untouched: move it away to start over") from e
        hist_path = self.dir / "history.json"
        history = json.loads(hist_path.read_text())[:step] if hist_path.exists() else []
        return state, history

    def save(self, step: int, state, history: list) -> None:
        """Checkpoint `state` as chunk `step` (orbax writes to a temp dir and renames), then the history."""
        self.ckpt.save(step, args=ocp.args.StandardSave(state))
        self.ckpt.wait_until_finished()
        write_json(self.dir / "history.json", history)

    @staticmethod
    def check_finite(metrics: dict, chunk: int) -> None:
        """Raise FloatingPointError if a run reported a non-finite loss (`nan_step` >= 0) in this chunk."""
        nan = np.asarray(metrics.get("nan_step", -1)).reshape(-1)
        bad = np.flatnonzero(nan >= 0)
        if bad.size:
            raise FloatingPointError(
                f"non-finite loss at gradient update {int(nan[bad[0]])} of run {int(bad[0])} (chunk {chunk}); "
                "that update was not applied and nothing after it was saved")

    def close(self):
        self.ckpt.close()


def run_chunks(run: Run, init_fn, chunk_fn, n_chunks: int, desc: str, record, total: int | None = None):
    """Resume `run`, then call `chunk_fn(state) -> (state, metrics)` up to chunk `n_chunks` with a tqdm bar,
    stopping on a non-finite loss and checkpointing after each chunk; `record(metrics)` is the chunk's
    history entry. Returns (state, history)."""
    state, history = run.resume(init_fn)
    bar = tqdm(range(len(history), n_chunks), initial=len(history), total=total or n_chunks, desc=desc,
               file=sys.stderr)
    for c in bar:
        t0 = time.perf_counter()
        state, m = chunk_fn(state)
        m = jax.device_get(m)
        Run.check_finite(m, c)
        rec = {"chunk": c + 1, "seconds": time.perf_counter() - t0, **record(m)}
        history.append(rec)
        run.save(c + 1, state, history)
        bar.set_postfix({k: f"{v:.3g}" for k, v in rec.items() if isinstance(v, float) and k != "seconds"})
    bar.close()
    return state, history
