"""`experiments.skill_optimum`: the search over skill sequences bounds every high-level policy."""

import pytest

from experiments import oracle_ceiling, skill_optimum


def test_the_search_beats_or_ties_the_scripted_policy_on_the_same_layouts():
    """Per layout, no skill sequence the scripted policy runs can be cheaper than the search's best, so the
    ceiling's SPL is >= the script's on the same layouts (the same keys), and <= 1."""
    r = skill_optimum.search("KeyCorridorGoal-S3R3", 3, seed=0, depth=30, progress=False, batch=64)
    s = oracle_ceiling.run_task("KeyCorridorGoal-S3R3", 3, seed=0)
    assert r["solved"] == 1.0 and r["exhausted"]
    assert s["spl"] - 1e-6 <= r["spl_ceiling"] <= 1.0
    assert r["mean_best_skill_steps"] <= s["mean_steps"] + 1e-6
    per = r["per_layout"]
    assert all(b >= o for b, o in zip(per["best_skill_steps"], per["optimal_steps"], strict=True))


@pytest.mark.slow  # a 25x25 grid's 13 executions compile for ~60 s on the CI CPU
def test_multiroom_is_solved_at_the_bfs_optimum():
    """GoTo(door) / OpenDoor / GoTo(goal) walk MultiRoom's only path, so the skills reach the primitive optimum."""
    r = skill_optimum.search("MultiRoom-N2-S4", 2, seed=1, depth=10, progress=False, batch=8)
    assert r["solved"] == 1.0 and r["spl_ceiling"] == pytest.approx(1.0)


@pytest.mark.parametrize("argv", [["--episodes", "0"], ["--tasks", "Nowhere"]])
def test_bad_arguments_are_refused(argv):
    with pytest.raises(SystemExit):
        skill_optimum.main(argv)
