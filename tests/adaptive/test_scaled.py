"""Tests of psychoclick.adaptive.scaled: a procedure on log10 of the level."""

from __future__ import annotations

import math

import numpy as np
import pytest
from adaptive.support import N, Y, quest, stair

from psychoclick.adaptive import (
    Interleaved,
    Log10Levels,
    Quest,
    QuestSettings,
    p_yes,
    procedure_from_config,
)

SHIPPED_QUEST = {  # protocols/ub_staircase.yaml's QUEST
    "method": "quest",
    "scale": "log10",
    "start_guess": -0.82,
    "start_sd": 0.3,
    "gamma": 0.03,
    "p_threshold": 0.75,
    "beta": 3.5,
    "delta": 0.01,
    "grain": 0.005,
    "range": 3.0,
    "psychometric": "normal",
    "n_trials": 40,
    "min_value": -2.301,
    "max_value": -0.301,
}


def test_levels_are_ten_to_the_procedures_intensity():
    procedure = procedure_from_config(SHIPPED_QUEST)
    assert isinstance(procedure, Log10Levels) and isinstance(procedure.procedure, Quest)
    assert procedure.next_level() == 10**-0.82
    after = procedure.update(procedure.next_level(), True)
    # The procedure is updated at log10 of the level as presented ...
    assert after.procedure.history == ((math.log10(10**-0.82), True),)
    assert after.history == ((10**-0.82, True),)
    # ... which is the PsychoPy QUEST given log10 values
    direct = Quest(settings=procedure.settings).update(math.log10(10**-0.82), True)
    assert after.procedure == direct
    assert after.next_level() == 10 ** direct.next_level()


def test_estimate_is_a_level_and_its_sd_in_log10_units():
    procedure = procedure_from_config(SHIPPED_QUEST)
    for yes in (Y, Y, N, Y, N, N, Y, Y):
        procedure = procedure.update(procedure.next_level(), yes)
    inner = procedure.procedure.estimate()
    estimate = procedure.estimate()
    assert estimate.threshold == 10**inner.threshold and estimate.sd == inner.sd
    assert estimate.n == 8
    # QUEST's options pass through: the posterior mean, as a level
    assert procedure.estimate(method="mean").threshold == 10 ** procedure.procedure.mean()
    low, high = procedure.procedure.interval()
    assert procedure.interval() == (10**low, 10**high)
    assert 0 < procedure.interval()[0] < estimate.threshold < procedure.interval()[1]


@pytest.mark.parametrize("seed", range(3))
def test_a_log10_quest_interval_stays_above_zero_where_a_linear_one_does_not(seed):
    # Issue 24 item 6: a 0.08 m/s observer's trials under the shipped QUEST, and the same
    # trials on a linear U_B axis (the protocol before it), whose interval reaches below 0.
    procedure = procedure_from_config(SHIPPED_QUEST)
    rng = np.random.default_rng(seed)
    while not procedure.finished:
        level = procedure.next_level()
        yes = rng.random() < p_yes(procedure.settings, math.log10(level), math.log10(0.08))
        procedure = procedure.update(level, bool(yes))
    low, high = procedure.interval()
    assert 0 < low < 0.08 < high
    linear = Quest(settings=QuestSettings(
        start_guess=0.15, start_sd=0.1, gamma=0.03, p_threshold=0.75, beta=3.5, delta=0.01,
        grain=0.002, range=0.5, psychometric="normal", n_trials=40))
    for level, yes in procedure.history:
        linear = linear.update(level, yes)
    assert linear.interval()[0] < 0


def test_levels_stay_within_the_bounds_and_above_zero():
    rng = np.random.default_rng(0)
    procedure = procedure_from_config(SHIPPED_QUEST)
    settings = procedure.settings
    while not procedure.finished:
        level = procedure.next_level()
        assert 10**-2.301 <= level <= 10**-0.301
        # an observer far below the range: QUEST walks down to min_value and stays
        procedure = procedure.update(
            level, bool(rng.random() < p_yes(settings, math.log10(level), -3))
        )
    assert procedure.next_level() is None and len(procedure.history) == 40
    assert procedure.min_level() == 10**-2.301 and procedure.max_level() == 10**-0.301


def test_rebuilding_from_the_recorded_levels_gives_the_same_state():
    # A session resumes from trials.csv's levels: the same floats, the same log10, the same state.
    rng = np.random.default_rng(3)
    live = Log10Levels(procedure=quest(start_guess=-1.0, n_trials=15))
    while not live.finished:
        live = live.update(live.next_level(), bool(rng.random() < 0.6))
    rebuilt = Log10Levels(procedure=quest(start_guess=-1.0, n_trials=15))
    for level, yes in live.history:
        rebuilt = rebuilt.update(float(repr(level)), yes)
    assert rebuilt == live


def test_a_log10_staircase_steps_in_log10_units():
    procedure = Log10Levels(procedure=stair(start=-1.0, step_sizes=(0.5,)))
    assert procedure.next_level() == pytest.approx(0.1)
    procedure = procedure.update(0.1, Y)  # the initial 1-down rule
    assert procedure.next_level() == pytest.approx(10**-1.5)
    procedure = procedure.update(procedure.next_level(), N)
    assert procedure.reversals == (pytest.approx(10**-1.5),)


def test_interleaves_with_a_linear_procedure():
    procedures = {"s": stair(start=0.3), "q": procedure_from_config(SHIPPED_QUEST)}
    inter = Interleaved(procedures, order="sequential")
    for _ in range(6):
        name, level = inter.next_trial()
        inter = inter.update(name, level, True)
    again = Interleaved.from_history(procedures, list(inter.history), order="sequential")
    assert again == inter
    assert all(level > 0 for name, level, _ in inter.history if name == "q")


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ({"scale": "log"}, r"'scale' must be one of 'linear', 'log10' \(got scale='log'\)"),
        ({"scael": "log10"}, r"unknown key 'scael' for method 'quest' \(did you mean 'scale'\?\)"),
    ],
)
def test_scale_errors_name_field_rule_and_value(change, pattern):
    cfg = {k: v for k, v in SHIPPED_QUEST.items() if k != "scale"} | change
    with pytest.raises(ValueError, match=pattern):
        procedure_from_config(cfg)


def test_a_level_at_or_below_zero_is_refused():
    procedure = procedure_from_config(SHIPPED_QUEST)
    with pytest.raises(
        ValueError,
        match=r"'level' must be greater than 0 for a procedure on a log10 scale \(got trial 0 level=0.0\)",
    ):
        procedure.update(0.0, True)


def test_linear_is_the_default_scale():
    cfg = {k: v for k, v in SHIPPED_QUEST.items() if k != "scale"}
    assert isinstance(procedure_from_config(cfg), Quest)
    assert isinstance(procedure_from_config(cfg | {"scale": "linear"}), Quest)


def test_a_protocol_checks_the_levels_of_a_log10_procedures_bounds(tmp_path):
    from pathlib import Path

    from psychoclick.experiment.protocol import validate_file

    shipped = Path(__file__).resolve().parents[2] / "protocols" / "ub_staircase.yaml"
    path = tmp_path / "p.yaml"
    # 10**1.2 = 15.8 m/s: beyond u_b_m_s's [0, 10] (in log10 units -0.301 is 0.5 m/s)
    path.write_text(shipped.read_text().replace("max_value: -0.301", "max_value: 1.2"))
    loaded, errors, _ = validate_file(path)
    assert loaded is None
    assert any(
        "design.adaptive.procedures.quest.max_value: 10**max_value = 15.85 must be" in e
        and "(scale: log10) (got 1.2)" in e
        for e in errors
    ), errors
    loaded, errors, _ = validate_file(shipped)
    assert loaded is not None and not errors
