"""Skill-transition shards: one `.npz` file per chunk of chained trajectories, written atomically.

Format (`shard_00000.npz`, ...; `manifest.json` beside them holds the collector's config). A shard holds
B trajectories of L skills each; observation arrays have L + 1 entries per trajectory (the state before
each skill, and the last one after it), so a transition t is (obs[:, t], skill[:, t], obs[:, t + 1]):

| key | dtype, shape | what |
|---|---|---|
| `rgb` | uint8 [B, L+1, S, S, 3] | the camera image |
| `depth` | uint16 [B, L+1, S, S] | depth in millimetres (0: nothing hit) |
| `state` | float32 [B, L+1, D] | the privileged state (`Obs.vector`: object positions, presence, held, TCP) |
| `closed` | float32 [B, L+1, 90] | every skill's closed-form value there (`closed_form_values`): 1 and 0 are exact (a held relation ends at once, an absent pair is a no-op: zero-step executions), gamma ** 14 is a guess until a move is run |
| `skill` | int16 [B, L] | the skill run |
| `success` | bool [B, L] | it succeeded |
| `steps` | uint8 [B, L] | its control steps T (0: the relation already held, or a no-op) |
| `value` | float32 [B, L] | gamma ** T * 1{success}, the critics' target at obs[:, t] |

A file that does not read back (truncated, not a zip, a key missing) raises `CorruptShard` naming it.
"""

import json
import os
import pathlib
import tempfile
import zipfile

import numpy as np

KEYS = {"rgb": np.uint8, "depth": np.uint16, "state": np.float32, "closed": np.float32, "skill": np.int16,
        "success": np.bool_, "steps": np.uint8, "value": np.float32}


class CorruptShard(RuntimeError):
    pass


def shard_path(folder, i: int) -> pathlib.Path:
    return pathlib.Path(folder) / f"shard_{i:05d}.npz"


def write_shard(folder, i: int, arrays: dict) -> pathlib.Path:
    """Write shard i atomically (a temp file renamed into place), so a killed collector leaves no half file."""
    missing = set(KEYS) - set(arrays)
    if missing:
        raise ValueError(f"write_shard: missing arrays {sorted(missing)}; a shard holds {sorted(KEYS)}")
    path = shard_path(folder, i)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp.npz")
    with os.fdopen(fd, "wb") as f:
        np.savez(f, **{k: np.asarray(arrays[k], KEYS[k]) for k in KEYS})
    os.replace(tmp, path)
    return path


def read_shard(path) -> dict:
    """The arrays of one shard; `CorruptShard` if it does not read back whole."""
    path = pathlib.Path(path)
    try:
        with np.load(path) as z:
            out = {k: z[k] for k in KEYS}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        raise CorruptShard(f"shard {path} cannot be read ({type(e).__name__}: {e}); delete it and resume the "
                           "collector to write it again") from e
    b, l1 = out["rgb"].shape[:2]
    if out["skill"].shape != (b, l1 - 1) or out["state"].shape[:2] != (b, l1):
        raise CorruptShard(f"shard {path} has inconsistent shapes: rgb {out['rgb'].shape}, skill "
                           f"{out['skill'].shape}, state {out['state'].shape}")
    return out


def complete_shards(folder) -> int:
    """The number of consecutive shards 0..n-1 present (a collector resumes at n)."""
    n = 0
    while shard_path(folder, n).exists():
        n += 1
    return n


def transitions(shard: dict, after: bool = True) -> dict:
    """A shard's transitions flattened to [B * L, ...]: obs (rgb, depth, state, closed) before and (with
    `after`) after as `next_*`, skill, success, steps, value."""
    b, l = shard["skill"].shape
    flat = lambda x: x.reshape(b * l, *x.shape[2:])
    out = {k: flat(shard[k]) for k in ("skill", "success", "steps", "value")}
    for k in ("rgb", "depth", "state", "closed"):
        out[k] = flat(shard[k][:, :-1])
        if after:
            out[f"next_{k}"] = flat(shard[k][:, 1:])
    return out


def bytes_per_transition(shard: dict) -> float:
    """Bytes per transition in memory (observations shared by consecutive transitions of a trajectory)."""
    return sum(v.nbytes for v in shard.values()) / shard["skill"].size


def read_manifest(folder) -> dict | None:
    p = pathlib.Path(folder) / "manifest.json"
    return json.loads(p.read_text()) if p.exists() else None
