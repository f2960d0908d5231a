"""`probe_manip_camera`: an object whose centre pixel shows something nearer than its top counts as hidden."""

import numpy as np
import pytest

import envs.manip as manip
from envs.manip import render
from envs.manip.objects import OBJECTS
from experiments import probe_manip_camera as P
from vfs_jax.data import shards as S


def test_hidden_fraction_on_a_hand_built_shard(tmp_path):
    model = manip.make("Tabletop-O5").model
    cam_z = model.cam("overhead").pos[2]
    b, length, size, n = 1, 1, 16, len(OBJECTS)  # one trajectory of one skill: two observations
    state = np.zeros((b, length + 1, 53), np.float32)
    xyz = np.zeros((n, 3), np.float32)
    xyz[:, 0], xyz[:, 1] = 0.51, np.linspace(-0.2, 0.2, n)
    xyz[:, 2] = [o.half_height for o in OBJECTS]
    state[..., : 3 * n] = xyz.reshape(-1)
    state[..., 3 * n: 3 * n + 4] = 1.0  # objects 0..3 on the table
    depth = np.full((b, length + 1, size, size), 2000, np.uint16)  # nothing nearer than the table anywhere
    pix = np.round((render.project(model, xyz) + 1) / 2 * (size - 1)).astype(int)
    depth[0, 1, pix[2, 0], pix[2, 1]] = int((cam_z - 0.5) * 1000)  # in the second image, object 2 is under the arm
    arrays = {"rgb": np.zeros((b, length + 1, size, size, 3)), "depth": depth, "state": state,
              "closed": np.zeros((b, length + 1, 90)), "skill": np.zeros((b, length)), "success": np.ones((b, length)),
              "steps": np.zeros((b, length)), "value": np.ones((b, length))}
    S.write_shard(tmp_path, 0, arrays)
    out = P.hidden_fraction(tmp_path, 1)
    assert out["objects_on_table"] == 8 and out["hidden_at_centre"] == pytest.approx(1 / 8)
    with pytest.raises(SystemExit, match="--shards must be in"):
        P.main(["--data", str(tmp_path), "--shards", "3"])
