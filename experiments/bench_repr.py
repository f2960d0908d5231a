"""Costs and separation of the maze baseline encoders (issue 17).

    python -m experiments.bench_repr [--features 16,32] [--spread runs/repr/ae/cpu,runs/repr/cpc/cpu,oracle]
        [--json docs/bench_repr_cpu.json]

- Per-update time of the offline fit (`OfflineFit.chunk`, batch 128, 20 updates, the second call timed) for
  AE and CPC at each `GridEncoder` channel count, on random 25x25 grids.
- `--spread`: `train_repr.spread` (step distance / pair distance on the cached held-out transitions of the
  cpu preset) of each trained encoder folder, or of the exact Z(s) (`oracle`).
"""

import argparse
import json
import pathlib
import time

import jax
import numpy as np

from experiments import runinfo
from experiments import train_repr as TR
from vfs_jax.repr import OracleCritics
from vfs_jax.repr import baselines as B
from vfs_jax.repr.fit import OfflineConfig, OfflineFit
from vfs_jax.vfs import SkillObs


def _grids(n: int, rng) -> SkillObs:
    img = np.stack([rng.integers(0, 10, (n, 25, 25)), rng.integers(0, 6, (n, 25, 25)),
                    rng.integers(0, 3, (n, 25, 25))], -1).astype(np.uint8)
    return SkillObs(image=img, carrying=np.zeros((n, 2), np.uint8))


def update_ms(method: str, features: int, updates: int = 20, n: int = 2048) -> float:
    rng = np.random.default_rng(0)
    data = {"obs": _grids(n, rng), "next": _grids(n, rng)}
    fit = OfflineFit(OfflineConfig(batch=128, updates_per_chunk=updates), B.make(method, features=features))
    chunk = jax.jit(fit.chunk)
    fs, m = chunk(fit.init(jax.random.PRNGKey(0)), data)
    jax.block_until_ready(m)
    t = time.perf_counter()
    fs, m = chunk(fs, data)
    jax.block_until_ready(m)
    return 1000 * (time.perf_counter() - t) / updates


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--features", default="16,32")
    ap.add_argument("--spread", default="", help="comma list of train_repr folders and/or 'oracle'")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    out = {**runinfo.meta("flax", "optax"), "update_ms": {}, "spread": {}}
    for f in (int(x) for x in a.features.split(",") if x):
        for method in B.METHODS:
            out["update_ms"][f"{method}_{f}"] = update_ms(method, f)
            print(f"{method} features={f}: {out['update_ms'][f'{method}_{f}']:.0f} ms per update", flush=True)
    if a.spread:
        _, held = TR.transitions(TR.PRESETS["cpu"], 0, pathlib.Path("runs/repr/transitions_cpu_seed0.npz"))
        for src in a.spread.split(","):
            if src == "oracle":
                out["spread"][src] = TR.spread(OracleCritics(), (), held, n=512)
            else:
                _, enc, params = B.load_encoder(src)
                out["spread"][src] = TR.spread(enc, params, held)
            print(src, out["spread"][src], flush=True)
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
