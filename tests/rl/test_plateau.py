"""The early-stop rule: the last `patience` curve evaluations after epsilon's decay, every run at the bar."""

import pytest

from vfs_jax.rl.plateau import Plateau


def _hist(evals):  # evaluations at even chunks, none at odd ones
    out = []
    for i, e in enumerate(evals):
        out += [{"chunk": 2 * i + 1}, {"chunk": 2 * i + 2, "eval_success": e}]
    return out


def test_stops_only_after_patience_evaluations_with_every_run_at_the_bar():
    rule = Plateau(0.95, 3)
    h = _hist([[0.0, 0.0], [1.0, 1.0], [1.0, 0.95], [1.0, 1.0]])
    assert rule.reached(h, first_chunk=1)
    assert not rule.reached(h[:-1], first_chunk=1)  # two evaluations at the bar only
    low = _hist([[1.0, 1.0], [1.0, 0.9], [1.0, 1.0], [1.0, 1.0]])  # one run under the bar breaks the streak
    assert not rule.reached(low, first_chunk=1)
    assert rule.reached(low + _hist([[1.0, 1.0]])[1:], first_chunk=1)


def test_evaluations_before_epsilon_has_decayed_do_not_count():
    h = _hist([[1.0]] * 4)  # evaluations at chunks 2, 4, 6, 8
    assert Plateau(0.95, 3).reached(h, first_chunk=4)
    assert not Plateau(0.95, 3).reached(h, first_chunk=5)  # only chunks 6 and 8 count
    assert not Plateau(0.95, 1).reached(h, first_chunk=9)


def test_config_scope_stops_once_one_configs_seeds_all_hold():
    cfg = [0, 0, 1, 1]  # two configs x two seeds
    h = _hist([[1.0, 1.0, 0.2, 1.0]] * 3)  # config 0 holds; config 1's first seed does not
    assert Plateau(0.95, 3, scope="config").reached(h, 1, cfg)
    assert not Plateau(0.95, 3).reached(h, 1, cfg)  # scope all: every run
    split = _hist([[1.0, 0.2, 0.2, 1.0]] * 3)  # one seed of each config under the bar
    assert not Plateau(0.95, 3, scope="config").reached(split, 1, cfg)
    assert Plateau(0.95, 3, scope="config").reached(split, 1, [0, 1, 1, 0])  # runs 0 and 3 as one config
    mixed = _hist([[1.0, 1.0, 0.2, 1.0], [0.2, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]])  # neither holds 3 in a row
    assert not Plateau(0.95, 3, scope="config").reached(mixed, 1, cfg)
    assert not Plateau(0.95, 3, scope="config").reached(h, 1, None)  # no configs given: every run


@pytest.mark.parametrize("text, want", [("0.9:2", Plateau(0.9, 2)), ("off", None), ("1:1", Plateau(1.0, 1)),
                                        ("0.95:3:config", Plateau(0.95, 3, "config"))])
def test_parse(text, want):
    assert Plateau.parse(text) == want


@pytest.mark.parametrize("text, field", [("0.9", "SUCCESS:PATIENCE"), ("a:2", "SUCCESS:PATIENCE"),
                                         ("0.9:2:1", "SUCCESS:PATIENCE"), ("1.5:2", "Plateau.success"),
                                         ("0.9:0", "Plateau.patience"), ("0.9:2:any", "SCOPE one of all, config")])
def test_bad_rules_are_refused_naming_the_field(text, field):
    with pytest.raises(ValueError, match=field):
        Plateau.parse(text)


def test_the_table_names_the_rows_the_rule_stopped():
    from experiments.maze_tables import _stopped

    rows = {"A": {"chunks": 20, "chunks_trained": 10, "stop": {"success": 0.95, "patience": 3}},
            "B": {"chunks": 40, "chunks_trained": 40, "stop": {"success": 0.95, "patience": 3}},
            "C": {"chunks": 20}}  # a row written before the rule
    line = _stopped(rows)
    assert "A after 10 of 20 chunks" in line and "B" not in line and "C" not in line and ">= 0.95" in line
    assert _stopped({"B": rows["B"], "C": rows["C"]}) == ""
    swept = {"A": {**rows["A"], "stop": {"success": 0.95, "patience": 3, "scope": "config"}}}
    assert "every seed of one config at >= 0.95" in _stopped(swept) and "every seed at" in line
