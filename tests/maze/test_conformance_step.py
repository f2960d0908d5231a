"""Step equivalence with the real `minigrid` package on imported layouts (issue: >= 50 x 300 per env)."""

from collections import Counter

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs.maze as M
from tests.marks import ci_cases
from tests.maze.conftest import batched_replay
from tests.maze.helpers import record_rollout

LAYOUTS, STEPS = 50, 300
REQUIRED = {
    "MultiRoom": {"door_open", "door_close", "success", "blocked_forward", "truncated"},
    "KeyCorridorGoal": {"pickup_key", "unlock", "drop", "door_open", "success", "blocked_forward"},
    "KeyCorridor": {"pickup_key", "unlock", "pickup_ball", "drop", "door_open", "success", "blocked_forward"},
    "DoorKey": {"pickup_key", "unlock", "door_open", "success", "drop"},
    "FourRooms": {"success", "blocked_forward", "truncated"},
}


# CI: one task per step rule set (rooms and doors, key and locked door, goal square, DoorKey); the rest slow
@pytest.mark.parametrize("name", ci_cases(M.NAMES, ("MultiRoom-N2-S4", "KeyCorridor-S3R3", "KeyCorridorGoal-S3R3",
                                                    "DoorKey-8x8")))
def test_step_equivalence(name):
    mg = M.make_minigrid(name)
    rng = np.random.default_rng(1234)
    starts, rollouts, seen = [], [], Counter()
    for seed in range(LAYOUTS):
        mg.reset(seed=seed)
        starts.append(M.from_minigrid(mg))
        roll = record_rollout(mg, seed, STEPS, rng)
        rollouts.append(roll)
        seen.update(roll[5])
    state = jax.tree.map(lambda *xs: jnp.stack(xs), *starts)
    actions = jnp.asarray(np.stack([r[0] for r in rollouts]), jnp.int32)
    obs, rew, term, trunc = jax.device_get(batched_replay(name)(state, actions))
    for i, (_, r_obs, r_rew, r_term, r_trunc, _) in enumerate(rollouts):
        bad = np.flatnonzero(np.any(obs[i] != r_obs, axis=(1, 2, 3)))
        assert bad.size == 0, f"{name} layout {i}: observation differs first at step {bad[0]}"
        np.testing.assert_allclose(rew[i], r_rew, atol=1e-6, err_msg=f"{name} layout {i}: reward")
        np.testing.assert_array_equal(term[i], r_term, err_msg=f"{name} layout {i}: terminated")
        np.testing.assert_array_equal(trunc[i], r_trunc, err_msg=f"{name} layout {i}: truncated")
    family = next(k for k in REQUIRED if name.startswith(k))
    missing = REQUIRED[family] - set(seen)
    assert not missing, f"{name}: the replay never exercised {sorted(missing)} (seen: {dict(seen)})"
