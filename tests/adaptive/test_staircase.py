"""Tests of psychoclick.adaptive.staircase: rules, stop rules, convergence, replay,
settings and parity with PsychoPy's StairHandler."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from adaptive.support import N, Y, run, stair, until_finished
from hypothesis import given, settings
from hypothesis import strategies as st

from psychoclick.adaptive import ProcedureFinishedError, Staircase, StaircaseSettings
from psychoclick.errors import ParameterError

# ----------------------------------------------------------------------------- staircase rules


def test_one_up_two_down_hand_worked_with_initial_rule():
    # 1-up/1-down until the first reversal (which also takes a 1-up/1-down step), then
    # 2 yes -> down, 1 no -> up.
    s = run(stair(), [Y, Y, N, Y, Y, N])
    assert s.levels == pytest.approx([0.5, 0.4, 0.3, 0.4, 0.4, 0.3])
    assert s.next_level() == pytest.approx(0.4)
    assert s.reversals == pytest.approx([0.3, 0.4, 0.3])
    assert s.reversal_indices == (2, 4, 5)
    assert s.direction == "up"


def test_one_up_two_down_hand_worked_without_initial_rule():
    s = run(stair(apply_initial_rule=False), [Y, Y, Y, Y, N])
    assert s.levels == pytest.approx([0.5, 0.5, 0.4, 0.4, 0.3])
    assert s.next_level() == pytest.approx(0.4)
    # the first step down leaves 'start' and is no reversal
    assert s.reversals == pytest.approx([0.3])


def test_yes_no_runs_are_counted_since_the_last_level_change():
    # Y N Y: no two consecutive yes after the first reversal, so 1-up-2-down never steps down.
    s = run(stair(apply_initial_rule=False), [Y, N, Y, N, Y])
    assert s.levels == pytest.approx([0.5, 0.5, 0.6, 0.6, 0.7])
    assert s.next_level() == pytest.approx(0.7)


def test_step_size_moves_along_the_list_at_each_reversal():
    s = stair(start=0.3, step_sizes=(0.08, 0.04, 0.02), n_reversals=10)
    assert s.step_size == 0.08
    s = run(s, [Y, N, Y, Y, N])
    assert s.levels == pytest.approx([0.3, 0.22, 0.26, 0.26, 0.24])
    assert s.reversals == pytest.approx([0.22, 0.26, 0.24])
    assert s.next_level() == pytest.approx(0.26)
    # beyond the end of the list the last step is kept
    assert s.step_size == 0.02


def test_levels_are_clipped_to_the_range():
    s = stair(start=0.1, step_sizes=(0.08,), n_down=1, min_value=0.0, max_value=0.2)
    s = run(s, [Y, Y, Y, N, N, N, N])
    assert s.levels == pytest.approx([0.1, 0.02, 0.0, 0.0, 0.08, 0.16, 0.2])
    assert s.next_level() == pytest.approx(0.2)


def test_log_steps_are_in_log10_units():
    s = stair(start=1.0, step_sizes=(0.5,), step_type="log", n_down=1)
    s = run(s, [Y, Y, N])
    assert s.levels == pytest.approx([1.0, 10**-0.5, 10**-1.0])
    assert s.next_level() == pytest.approx(10**-0.5)


def test_db_steps_are_in_20_log10_units():
    s = stair(start=1.0, step_sizes=(6.0,), step_type="db", n_down=1, min_value=0.3)
    s = run(s, [Y, Y, N])
    assert s.levels == pytest.approx([1.0, 10 ** (-6 / 20), 0.3])  # 10**(-12/20) < 0.3
    assert s.next_level() == pytest.approx(0.3 * 10 ** (6 / 20))


def test_log_staircase_estimate_is_the_geometric_mean_and_sd_in_step_units():
    s = stair(start=1.0, step_sizes=(1.0,), step_type="db", n_down=1)
    s = run(s, [Y, N, Y, N, Y])  # reversals at 10**(-1/20), 1, 10**(-1/20), 1
    est = s.estimate()
    assert est.n == 2
    assert est.threshold == pytest.approx(10 ** (-0.5 / 20))
    assert est.sd == pytest.approx(np.std([-1.0, 0.0], ddof=1))  # dB


def test_estimate_drops_the_first_two_reversals_by_default():
    s = run(stair(step_sizes=(0.1,), n_down=1), [Y, Y, N, Y, N, Y, N])
    # levels 0.5 0.4 0.3 0.4 0.3 0.4 0.3 -> reversals at 0.3 0.4 0.3 0.4 0.3
    assert s.reversals == pytest.approx([0.3, 0.4, 0.3, 0.4, 0.3])
    assert s.estimate().threshold == pytest.approx((0.3 + 0.4 + 0.3) / 3)
    assert s.estimate().n == 3
    assert s.estimate(n_last=2).threshold == pytest.approx(0.35)
    with pytest.raises(ParameterError, match=r"'n_last' must be at most .*n_last=6, reversals=5"):
        s.estimate(n_last=6)
    two = run(stair(n_down=1), [Y, N, Y])
    assert two.estimate().n == 2  # not enough to drop any
    with pytest.raises(ParameterError, match="at least 1 reversal"):
        stair().estimate()


def test_interval_is_the_t_interval_of_the_reversals_it_averages():
    s = run(stair(step_sizes=(0.1,), n_down=1), [Y, Y, N, Y, N, Y, N])
    # reversals 0.3 0.4 0.3 0.4 0.3: the last 3 averaged, mean 1/3, sd sqrt(1/300)
    half = 4.302652729911275 * math.sqrt(1 / 300) / math.sqrt(3)  # t(0.975, 2) sd / sqrt(n)
    assert s.interval(0.95) == pytest.approx((1 / 3 - half, 1 / 3 + half))
    assert s.interval(0.95, n_last=2)[0] < 0.35 < s.interval(0.95, n_last=2)[1]
    one = run(stair(n_down=1), [Y, N])
    assert len(one.reversals) == 1 and all(math.isnan(v) for v in one.interval())
    with pytest.raises(ParameterError, match="at least 1 reversal"):
        stair().interval()
    with pytest.raises(ParameterError, match=r"'confidence' must be .* \(got confidence=1.0\)"):
        s.interval(1.0)


def test_a_log_interval_is_geometric():
    s = stair(start=1.0, step_sizes=(1.0,), step_type="db", n_down=1)
    s = run(s, [Y, N, Y, N, Y, N])  # reversals at 10**(-1/20), 1, 10**(-1/20), 1
    low, high = s.interval()
    assert low * high == pytest.approx(s.estimate().threshold ** 2)  # symmetric in dB


# ----------------------------------------------------------------------------- stop rules


def test_stops_after_n_reversals():
    s = run(stair(n_down=1, n_reversals=3), [Y, N, Y])
    assert len(s.reversals) == 2 and not s.finished  # the first step leaves 'start'
    s = run(s, [N])
    assert s.finished and s.next_level() is None
    with pytest.raises(ProcedureFinishedError):
        s.update(0.4, True)


def test_n_reversals_defaults_to_the_number_of_step_sizes():
    s = stair(step_sizes=(0.1, 0.05), n_reversals=None, n_down=1)
    assert s.settings.min_reversals == 2
    s = run(s, [Y, N])
    assert not s.finished
    assert run(s, [Y]).finished


def test_n_trials_is_a_minimum_on_top_of_the_reversals():
    s = run(stair(n_down=1, n_reversals=2, n_trials=6), [Y, N, Y, Y, Y])
    assert len(s.reversals) >= 2 and not s.finished
    assert run(s, [Y]).finished


def test_max_trials_caps_a_run_that_never_reverses():
    s = stair(start=0.2, min_value=0.0, n_reversals=4, max_trials=5)
    s = run(s, [Y] * 5)  # clipped at 0 and never reverses
    assert s.levels == pytest.approx([0.2, 0.1, 0.0, 0.0, 0.0]) and s.reversals == () and s.finished


def test_staircase_steps_from_its_own_suggestion_not_the_reported_level():
    # PsychoPy semantics: a level rounded in trials.csv changes the recorded reversal level
    # but not the level path.
    exact = run(stair(step_sizes=(0.1 / 3,)), [Y, N, Y, Y])
    rounded = Staircase.from_history(
        exact.settings, [(round(lvl, 3), r) for lvl, r in exact.history]
    )
    assert rounded.next_level() == exact.next_level()
    assert rounded.reversals == tuple(round(v, 3) for v in exact.reversals)


# ----------------------------------------------------------------------------- convergence


def logistic_observer(mu, spread):
    return lambda level, rng: bool(rng.random() < 1.0 / (1.0 + math.exp(-(level - mu) / spread)))


def test_one_up_two_down_converges_near_the_70_7_percent_point():
    # Levitt (1971): 1-up-2-down tracks P(yes) = sqrt(1/2). Logistic observer: that point is
    # mu + s * ln(p / (1 - p)). 300 seeded observers; the mean estimate's standard error is
    # ~0.0007 and the known small bias of up/down tracking is ~0.05 s, so 0.005 (s/6, half the
    # final step) is a safe but meaningful tolerance.
    mu, spread = 0.3, 0.03
    p = math.sqrt(0.5)
    target = mu + spread * math.log(p / (1 - p))
    cfg = StaircaseSettings(
        start=0.45,
        step_sizes=(0.04, 0.02, 0.01),
        step_type="lin",
        n_up=1,
        n_down=2,
        min_value=0.0,
        max_value=0.6,
        n_reversals=14,
    )
    observer = logistic_observer(mu, spread)
    estimates = []
    for child in np.random.SeedSequence(2024).spawn(300):
        rng = np.random.default_rng(child)
        s = Staircase(settings=cfg)
        while (level := s.next_level()) is not None:
            s = s.update(level, observer(level, rng))
        estimates.append(s.estimate().threshold)
    assert np.mean(estimates) == pytest.approx(target, abs=0.005)
    # and it is not simply the 50 % point
    assert abs(np.mean(estimates) - mu) > 0.015


# ----------------------------------------------------------------------------- from_history


@st.composite
def staircase_settings(draw):
    step_type = draw(st.sampled_from(["lin", "log", "db"]))
    n_steps = draw(st.integers(1, 3))
    if step_type == "lin":
        steps = draw(st.lists(st.floats(0.01, 0.2), min_size=n_steps, max_size=n_steps))
        lo, start, hi = 0.0, draw(st.floats(0.0, 1.0)), 1.0
    else:
        unit = 1.0 if step_type == "log" else 20.0
        steps = draw(
            st.lists(st.floats(0.02 * unit, 0.5 * unit), min_size=n_steps, max_size=n_steps)
        )
        lo, start, hi = 1e-3, draw(st.floats(1e-3, 10.0)), 10.0
    return StaircaseSettings(
        start=start,
        step_sizes=tuple(steps),
        step_type=step_type,
        n_up=draw(st.integers(1, 3)),
        n_down=draw(st.integers(1, 3)),
        min_value=draw(st.sampled_from([None, lo])),
        max_value=draw(st.sampled_from([None, hi])),
        n_trials=draw(st.sampled_from([None, 10])),
        n_reversals=draw(st.sampled_from([None, 3, 6])) if n_steps <= 3 else None,
        apply_initial_rule=draw(st.booleans()),
        max_trials=draw(st.sampled_from([None, 40])),
    )


@settings(max_examples=150, deadline=None)
@given(cfg=staircase_settings(), responses=st.lists(st.booleans(), max_size=60))
def test_staircase_from_history_rebuilds_the_same_state(cfg, responses):
    live = until_finished(Staircase(settings=cfg), responses)
    rebuilt = Staircase.from_history(cfg, list(live.history))
    assert rebuilt == live
    assert rebuilt.next_level() == live.next_level()
    assert rebuilt.reversals == live.reversals
    assert rebuilt.finished == live.finished
    assert rebuilt.step_size == live.step_size
    for level in live.levels:
        assert cfg.min_value is None or level >= cfg.min_value
        assert cfg.max_value is None or level <= cfg.max_value
    if live.reversals:
        a, b = rebuilt.estimate(), live.estimate()
        assert (a.threshold, a.n) == (b.threshold, b.n)
        assert a.sd == b.sd or (math.isnan(a.sd) and math.isnan(b.sd))


def test_from_history_rejects_trials_after_the_end_and_bad_items():
    s = run(stair(n_down=1, n_reversals=1), [Y, N])
    with pytest.raises(ProcedureFinishedError, match="finished after 2 trials"):
        Staircase.from_history(s.settings, list(s.history) + [(0.4, True)])
    with pytest.raises(ParameterError, match=r"got history\[0\] response='yes'"):
        Staircase.from_history(s.settings, [(0.5, "yes")])
    with pytest.raises(ParameterError, match=r"history\[1\]"):
        Staircase.from_history(s.settings, [(0.5, True), (0.4,)])
    log = stair(start=1.0, step_type="log").settings
    with pytest.raises(ParameterError, match=r"'level' must be greater than 0"):
        Staircase.from_history(log, [(0.0, True)])


def test_update_returns_a_new_state_and_leaves_the_old_one_alone():
    s0 = stair()
    s1 = s0.update(0.5, True)
    assert s0.history == () and s0.next_level() == 0.5
    assert s1.history == ((0.5, True),)


# ----------------------------------------------------------------------------- settings


def test_settings_messages_name_the_field_rule_and_value():
    with pytest.raises(
        ParameterError,
        match=re.escape(
            "'max_value' must be greater than 'min_value' (got min_value=0.4, max_value=0.1)"
        ),
    ):
        StaircaseSettings(
            start=0.3, step_sizes=(0.1,), step_type="lin", min_value=0.4, max_value=0.1
        )
    with pytest.raises(
        ParameterError, match=r"'start' must be at most 'max_value' \(got start=0.7"
    ):
        StaircaseSettings(start=0.7, step_sizes=(0.1,), step_type="lin", max_value=0.5)
    with pytest.raises(ParameterError, match=r"'n_reversals' must be at least the number of step"):
        StaircaseSettings(start=0.3, step_sizes=(0.1, 0.05), step_type="lin", n_reversals=1)
    with pytest.raises(ParameterError, match=r"'start' must be greater than 0 for step_type='db'"):
        StaircaseSettings(start=0.0, step_sizes=(2.0,), step_type="db")


def test_settings_are_frozen_and_normalised():
    cfg = StaircaseSettings(start=1, step_sizes=[0.1, 0.05], step_type="lin", n_reversals=4)
    assert cfg.step_sizes == (0.1, 0.05) and isinstance(cfg.start, float)
    assert StaircaseSettings(start=0.3, step_sizes=0.1, step_type="lin").step_sizes == (0.1,)
    with pytest.raises(AttributeError):
        cfg.start = 2.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        StaircaseSettings(0.3, (0.1,), "lin")  # type: ignore[misc]  # keyword-only


# ----------------------------------------------------------------------------- PsychoPy parity


class _PsychoPyStairReference:
    """An independent transcription of the StairHandler rules (psychopy/data/staircase.py):
    a correct-counter that grows on runs of equal answers and is zeroed by every step, a
    direction flag, the initial 1-up/1-down rule and step sizes indexed by reversal count."""

    def __init__(self, cfg: StaircaseSettings):
        self.cfg = cfg
        self.level = cfg.start
        self.data: list[bool] = []
        self.counter = 0
        self.direction = "start"
        self.reversal_levels: list[float] = []
        self.step = cfg.step_sizes[0]

    def respond(self, level: float, result: bool) -> None:
        cfg = self.cfg
        self.data.append(result)
        same = len(self.data) > 1 and self.data[-2] == result
        sign = 1 if result else -1
        self.counter = self.counter + sign if same else sign
        initial_phase = not self.reversal_levels and cfg.apply_initial_rule
        if initial_phase:
            reversal = self.direction == ("up" if result else "down")
            self.direction = "down" if result else "up"
        elif self.counter >= cfg.n_down:
            reversal = self.direction not in ("start", "down")
            self.direction = "down"
        elif self.counter <= -cfg.n_up:
            reversal = self.direction not in ("start", "up")
            self.direction = "up"
        else:
            reversal = False
        if reversal:
            self.reversal_levels.append(level)
            if len(cfg.step_sizes) > 1:
                n = len(self.reversal_levels)
                self.step = cfg.step_sizes[-1] if n >= len(cfg.step_sizes) else cfg.step_sizes[n]
        if initial_phase:
            self._move(down=result)
        elif self.counter >= cfg.n_down:
            self._move(down=True)
        elif self.counter <= -cfg.n_up:
            self._move(down=False)

    def _move(self, down: bool) -> None:
        cfg, step = self.cfg, self.step
        factor = {"db": 10.0 ** (step / 20.0), "log": 10.0**step}.get(cfg.step_type)
        if down:
            self.level = self.level / factor if factor else self.level - step
            if cfg.min_value is not None and self.level < cfg.min_value:
                self.level = cfg.min_value
        else:
            self.level = self.level * factor if factor else self.level + step
            if cfg.max_value is not None and self.level > cfg.max_value:
                self.level = cfg.max_value
        self.counter = 0


@settings(max_examples=150, deadline=None)
@given(cfg=staircase_settings(), responses=st.lists(st.booleans(), max_size=60))
def test_staircase_matches_the_psychopy_rules(cfg, responses):
    ours = Staircase(settings=cfg)
    ref = _PsychoPyStairReference(cfg)
    for r in responses:
        if ours.finished:
            break
        assert ours.next_level() == ref.level
        ref.respond(ref.level, r)
        ours = ours.update(ours.next_level(), r)
        assert ours.reversals == tuple(ref.reversal_levels)
    if not ours.finished:
        assert ours.next_level() == ref.level
