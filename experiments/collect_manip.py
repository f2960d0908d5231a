"""Collect table-top skill-transition shards (chained random valid skills with camera images).

    python -m experiments.collect_manip [--preset smoke|cpu|full] [--task Tabletop-O5] [--backend c|mjx]
                                        [--out DIR] [--json FILE]

Writes `<out>/shard_*.npz` and `manifest.json` (format: `vfs_jax.data.shards`); default out
`data/manip/<task>/<preset>`. Rerun to resume after a stop. Presets: `smoke` (CI, 2 tiny shards), `cpu`
(1e5 transitions, REDUCED, C MuJoCo), `full` (1e6 transitions, the paper's size; MJX on an accelerator).
The summary (transitions/s, bytes per transition, how often a relation already held) goes to --json.
"""

import argparse
import dataclasses
import pathlib
import sys
import time

import jax

from experiments import runinfo
from vfs_jax.data import shards as S
from vfs_jax.data.collect import BACKENDS, CollectConfig, Collector

PRESETS = {
    "smoke": dict(trajectories=4, chain=3, shards=2),
    "cpu": dict(trajectories=64, chain=16, shards=98),  # 100,352 transitions
    "full": dict(trajectories=256, chain=16, shards=245),  # 1,003,520 transitions
}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", choices=tuple(PRESETS), default=None, help="smoke, cpu (CPU default), full")
    p.add_argument("--task", default="Tabletop-O5")
    p.add_argument("--backend", choices=BACKENDS, default=None, help="c (CPU default) or mjx (accelerator default)")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--devices", type=int, default=None,
                   help="local devices the mjx backend splits each shard's trajectories over (default: all)")
    p.add_argument("--out", default=None)
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    cpu = jax.default_backend() == "cpu"
    preset = a.preset or ("cpu" if cpu else "full")
    backend = a.backend or ("c" if cpu else "mjx")
    try:
        cfg = CollectConfig(task=a.task, backend=backend, **PRESETS[preset])
    except ValueError as e:
        p.error(str(e))
    out = pathlib.Path(a.out or f"data/manip/{a.task}/{preset}")
    print(f"collect_manip preset={preset}{' (REDUCED)' if preset != 'full' else ''} {a.task} backend={backend}: "
          f"{cfg.transitions:,} transitions -> {out}", file=sys.stderr)
    before = S.complete_shards(out)
    t0 = time.perf_counter()
    Collector(cfg, a.threads, a.devices).run(out)
    secs = time.perf_counter() - t0
    n = S.complete_shards(out)
    sh = S.read_shard(S.shard_path(out, n - 1))
    new = (n - before) * cfg.trajectories * cfg.chain
    summary = {"preset": preset, "reduced": preset != "full", "config": dataclasses.asdict(cfg), "out": str(out),
               "shards": n, "transitions": n * cfg.trajectories * cfg.chain, "seconds": secs,
               "new_transitions": new, "transitions_per_s": new / secs if new else None,
               "bytes_per_transition": S.bytes_per_transition(sh),
               "last_shard": {"success": float(sh["success"].mean()), "already_held": float((sh["steps"] == 0).mean())},
               "command": " ".join(["python -m experiments.collect_manip", *(sys.argv[1:] if argv is None else argv)]),
               **runinfo.meta()}
    print({k: v for k, v in summary.items() if k not in ("config", "versions")}, file=sys.stderr)
    runinfo.write_json(a.json, summary)
    return summary


if __name__ == "__main__":
    main()
