"""How often the camera in a shard folder fails to see an object that is on the table (a diagnostic).

    python -m experiments.probe_manip_camera [--data data/manip/Tabletop-O5/cpu] [--shards 4]

For every stored observation and every object on the table, the depth at the pixel of its projected centre
(`envs.manip.render.project`, as the critics' keypoint targets) is compared with the depth of the object's top:
something more than 3 cm nearer the camera hides it there. Before the arm left the camera's view
(`envs.manip.scene.ROBOT_GROUP`) the arm, waiting at its home pose above the workspace, hid 5.5% of them over
the first two shards of the cpu collection (`--data` of `collect_manip --preset cpu` at commit 3822658); with it
out of view, 0.06%.
"""

import argparse
import json

import numpy as np

import envs.manip as manip
from envs.manip.objects import OBJECTS
from experiments.train_manip_critics import where_targets
from vfs_jax.data import shards as S


def hidden_fraction(folder, shards: int, task: str = "Tabletop-O5") -> dict:
    """Objects on the table in the first `shards` shards, and the fraction hidden at their centre pixel."""
    cam_z = manip.make(task).model.cam("overhead").pos[2]
    half_h = np.array([o.half_height for o in OBJECTS], np.float32)
    on, hidden = 0, 0
    for i in range(shards):
        z = S.read_shard(S.shard_path(folder, i))
        state, depth = z["state"].reshape(-1, z["state"].shape[-1]), z["depth"].reshape(-1, *z["depth"].shape[-2:])
        where = where_targets(task, state)  # each object's image (row, column) in [-1, 1] and presence
        present = where[..., 2] > 0.5
        size = depth.shape[-1]
        pix = np.clip(np.round((where[..., :2] + 1) / 2 * (size - 1)).astype(int), 0, size - 1)
        seen_mm = depth[np.arange(len(depth))[:, None], pix[..., 0], pix[..., 1]].astype(np.float32)
        top_mm = (cam_z - state[:, 2: 3 * len(OBJECTS): 3] - half_h) * 1000.0  # state: x, y, z per object first
        on += int(present.sum())
        hidden += int((present & (seen_mm < top_mm - 30.0)).sum())
    return {"folder": str(folder), "shards": shards, "objects_on_table": on, "hidden_at_centre": hidden / max(on, 1)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="data/manip/Tabletop-O5/cpu")
    ap.add_argument("--shards", type=int, default=1)
    ap.add_argument("--task", default="Tabletop-O5")
    a = ap.parse_args(argv)
    n = S.complete_shards(a.data)
    if not 1 <= a.shards <= n:
        raise SystemExit(f"--shards must be in 1..{n} (the complete shards in {a.data}), got {a.shards}")
    out = hidden_fraction(a.data, a.shards, a.task)
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
