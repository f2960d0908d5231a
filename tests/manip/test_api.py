"""Table-top naming and config checks fail with messages naming the field and the allowed values."""

import inspect
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

import envs.manip as T


@pytest.mark.parametrize("bad", [-1, 90, 2.0, True, "3"])
def test_skill_name_rejects_bad_ids(bad):
    with pytest.raises(ValueError, match=r"0\.\.89"):
        T.skill_name(bad)


def test_skill_name_and_index_accept_integer_scalars():
    assert T.skill_name(0) == "MoveANearB(bowl, cup)" and T.skill_name(np.int64(89)) == T.skill_name(jnp.int32(89))
    assert T.skill_index(jnp.int32(3), 0) == T.skill_index(np.int64(3), 0) == T.skill_index(3, 0)
    assert T.skill_index("apple", "bowl") == T.skill_index(3, 0)
    for bad in [(True, 0), (0, False), (1.0, 0), ("pear", 0), (3, 10)]:
        with pytest.raises(ValueError, match="allowed"):
            T.skill_index(*bad)


@pytest.mark.parametrize("field,value", [("n_on_table", 5.5), ("n_on_table", 11), ("image_size", "64"),
                                         ("substeps", 0), ("arm_noise", "0.1"), ("scene", {})])
def test_make_rejects_bad_config_fields(field, value):
    with pytest.raises(ValueError, match=f"EnvConfig.{field} must"):
        T.make("Tabletop-O5", **{field: value})


def test_scene_config_checks():
    with pytest.raises(ValueError, match="n_distractors must be an int in 0..5"):
        T.SceneConfig(n_distractors=2.5)
    with pytest.raises(ValueError, match="table_rgba"):
        T.SceneConfig(table_rgba=(1, 0, 0))
    with pytest.raises(ValueError, match="table_rgba"):
        T.SceneConfig(table_rgba=(1, 0, 0, 2))


def test_import_prints_nothing():
    out = subprocess.run([sys.executable, "-c", "import envs.manip"], capture_output=True, text=True, check=True)
    assert "warp" not in out.stdout.lower() and out.stdout == ""


def test_goal_api_documented():
    assert T.GOAL_KINDS == ("around", "two_groups", "pairs")
    for f in (T.Env.sample_goal, T.Env.goal_reached, T.ManipGymEnv, T.ManipGymEnv.reset, T.ManipGymEnv.step):
        assert inspect.getdoc(f), f
    assert "GOAL_KINDS" in inspect.getdoc(T.Env.sample_goal)
