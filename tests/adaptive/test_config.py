"""Tests of psychoclick.adaptive.config: procedures from YAML-style mappings."""

from __future__ import annotations

import pytest

from psychoclick.adaptive import Quest, Staircase, procedure_from_config

BRIEF_STAIRCASE = {
    "method": "staircase",
    "start": 0.3,
    "step_sizes": [0.08, 0.04, 0.02],
    "step_type": "lin",
    "n_up": 1,
    "n_down": 2,
    "min_value": 0.0,
    "max_value": 0.5,
    "n_reversals": 8,
}


def test_config_builds_a_staircase_and_a_quest():
    s = procedure_from_config(BRIEF_STAIRCASE)
    assert isinstance(s, Staircase)
    assert s.settings.step_sizes == (0.08, 0.04, 0.02) and s.next_level() == 0.3
    q = procedure_from_config(
        {
            "method": "quest",
            "start_guess": -0.5,
            "start_sd": 0.4,
            "gamma": 0.02,
            "n_trials": 30,
            "quest_method": "mean",
            "psychometric": "normal",
        }
    )
    assert isinstance(q, Quest) and q.settings.method == "mean" and q.next_level() == -0.5


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        (
            {"step_size": 0.1},
            r"unknown key 'step_size' for method 'staircase' \(did you mean 'step_sizes'\?\)",
        ),
        ({"n_dwon": 2}, r"unknown key 'n_dwon'.*did you mean 'n_down'"),
        (
            {"method": "staricase"},
            r"'method' must be one of 'staircase', 'quest' \(got method='staricase'\); did you mean 'staircase'",
        ),
        ({"method": "mean"}, r"quest_method"),
        ({"n_up": 0}, r"'n_up' must be at least 1 \(got n_up=0\)"),
        ({"n_down": 1.5}, r"'n_down' must be an integer \(got n_down=1.5\)"),
        ({"n_down": True}, r"'n_down' must be an integer \(got n_down=True\)"),
        ({"start": "0.3"}, r"'start' must be a number \(got start='0.3'\)"),
        (
            {"step_type": "linear"},
            r"'step_type' must be one of 'lin', 'log', 'db' \(got step_type='linear'\)",
        ),
        (
            {"step_sizes": [0.08, -0.04]},
            r"'step_sizes\[1\]' must be greater than 0 \(got step_sizes\[1\]=-0.04\)",
        ),
        (
            {"max_value": -0.1},
            r"'max_value' must be greater than 'min_value' \(got min_value=0.0, max_value=-0.1\)",
        ),
        ({"start": float("nan")}, r"'start' must be finite"),
    ],
)
def test_config_errors_name_field_rule_and_value(change, pattern):
    cfg = {**BRIEF_STAIRCASE, **change}
    with pytest.raises(ValueError, match=pattern):
        procedure_from_config(cfg)


def test_config_missing_keys_and_non_mapping():
    with pytest.raises(ValueError, match="missing required key 'method'"):
        procedure_from_config({"start": 0.3})
    with pytest.raises(ValueError, match=r"missing required key\(s\) 'start_sd', 'gamma'"):
        procedure_from_config({"method": "quest", "start_guess": 0.0, "n_trials": 5})
    with pytest.raises(ValueError, match="must be a mapping"):
        procedure_from_config([("method", "quest")])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"unknown key 'quest_metod'.*did you mean 'quest_method'"):
        procedure_from_config(
            {
                "method": "quest",
                "start_guess": 0.0,
                "start_sd": 1.0,
                "gamma": 0.0,
                "n_trials": 5,
                "quest_metod": "mean",
            }
        )
