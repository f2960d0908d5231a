"""render() is pixel-identical to MiniGrid's frames; from_minigrid imports and rejects correctly."""

import jax
import numpy as np
import pytest

import envs.maze as M
from tests.maze.helpers import full_obs


@pytest.mark.parametrize("name", ["MultiRoom-N6", "KeyCorridor-S6R3", "DoorKey-8x8"])
def test_render_matches_minigrid_frames(name):
    mg = M.make_minigrid(name)
    env = M.make(name)
    render = jax.jit(env.render)
    rng = np.random.default_rng(0)
    for seed in range(3):
        mg.reset(seed=seed)
        for _ in range(20):  # also after doors open, keys move, the agent turns
            mg.step(int(rng.choice([0, 1, 2, 2, 3, 5, 5])))
        ours = np.asarray(render(M.from_minigrid(mg)))
        np.testing.assert_array_equal(ours, mg.get_frame(highlight=False, tile_size=32))


def test_from_minigrid_roundtrip_observation():
    mg = M.make_minigrid("KeyCorridor-S3R3")
    mg.reset(seed=1)
    s = M.from_minigrid(mg)
    np.testing.assert_array_equal(np.asarray(M.observe(s)), full_obs(mg))
    assert int(s.max_steps) == mg.max_steps == 270
    assert tuple(np.asarray(s.target)) == (6, M.constants.COLOR_TO_IDX[mg.obj.color])


def test_from_minigrid_rejects_what_it_cannot_represent():
    from minigrid.core.world_object import Ball, Box

    mg = M.make_minigrid("DoorKey-8x8")
    mg.reset(seed=0)
    mg.grid.set(1, 1, Box("red", contains=Ball("blue")))
    with pytest.raises(ValueError, match="contains an object"):
        M.from_minigrid(mg)
    import gymnasium as gym

    other = gym.make("MiniGrid-Unlock-v0").unwrapped
    other.reset(seed=0)
    with pytest.raises(ValueError, match="overrides step"):
        M.from_minigrid(other)
