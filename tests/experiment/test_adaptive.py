"""Tests of psychoclick.experiment.adaptive: staircases, QUEST, interleaving and configs."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psychoclick.errors import ParameterError
from psychoclick.experiment.adaptive import (
    Interleaved,
    ProcedureFinishedError,
    Quest,
    QuestSettings,
    Staircase,
    StaircaseSettings,
    p_yes,
    procedure_from_config,
)


def run(proc, responses):
    """Feed responses at the suggested levels; return the final state."""
    for r in responses:
        proc = proc.update(proc.next_level(), r)
    return proc


def stair(**kw):
    base = dict(start=0.5, step_sizes=(0.1,), step_type="lin", n_up=1, n_down=2, n_reversals=20)
    base.update(kw)
    return Staircase(settings=StaircaseSettings(**base))


Y, N = True, False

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


def test_quest_converges_to_the_threshold_of_a_simulated_weibull_observer():
    # Levels in log10 units (QUEST's convention). The observer follows the model QUEST
    # assumes, with threshold T defined as P(yes) = p_threshold.
    cfg = QuestSettings(
        start_guess=math.log10(0.3),
        start_sd=0.5,
        gamma=0.02,
        delta=0.01,
        p_threshold=0.75,
        n_trials=40,
    )
    true_t = math.log10(0.15)
    estimates, sds = [], []
    for child in np.random.SeedSequence(7).spawn(100):
        rng = np.random.default_rng(child)
        q = Quest(settings=cfg)
        while (level := q.next_level()) is not None:
            q = q.update(level, bool(rng.random() < p_yes(cfg, level, true_t)))
        est = q.estimate()
        estimates.append(est.threshold)
        sds.append(est.sd)
    errors = np.asarray(estimates) - true_t
    assert np.mean(errors) == pytest.approx(0.0, abs=0.02)  # s.e. of the mean ~0.003
    assert np.mean(sds) < 0.2 * cfg.start_sd  # posterior far narrower than the prior
    # the posterior sd is calibrated: it matches the actual spread of the estimates
    rms = float(np.sqrt(np.mean(errors**2)))
    assert 0.67 < rms / np.mean(sds) < 1.5


# ----------------------------------------------------------------------------- QUEST details


def quest(**kw):
    base = dict(start_guess=0.0, start_sd=0.3, gamma=0.02, delta=0.01, n_trials=20)
    base.update(kw)
    return Quest(settings=QuestSettings(**base))


@pytest.mark.parametrize("psychometric", ["weibull", "normal"])
def test_psychometric_function_passes_through_p_threshold_and_has_the_asymptotes(psychometric):
    cfg = quest(psychometric=psychometric, p_threshold=0.7).settings
    assert p_yes(cfg, 0.4, 0.4) == pytest.approx(0.7)
    assert p_yes(cfg, -50.0, 0.0) == pytest.approx(cfg.gamma)
    assert p_yes(cfg, 50.0, 0.0) == pytest.approx(cfg.gamma + (1 - cfg.gamma) * (1 - cfg.delta))
    levels = np.linspace(-2, 2, 201)
    assert np.all(np.diff(p_yes(cfg, levels, 0.0)) >= 0)


def test_quest_first_trial_is_the_guess_and_one_update_is_bayes_rule():
    q = quest(start_guess=0.2)
    assert q.next_level() == 0.2
    x, prior = q.posterior()
    gauss = np.exp(-0.5 * ((x - 0.2) / 0.3) ** 2)
    assert prior == pytest.approx(gauss / gauss.sum())
    assert x.size == 501 and x[1] - x[0] == pytest.approx(0.01)
    q1 = q.update(0.2, False)
    expected = prior * (1 - p_yes(q.settings, 0.2, x))
    _, post = q1.posterior()
    assert post == pytest.approx(expected / expected.sum())
    # a 'no' at the guess moves the threshold belief up (stimulus was too weak)
    assert q1.mean() > q.mean()
    assert q1.next_level() == pytest.approx(q1.quantile(q.settings.quantile_order))


@pytest.mark.parametrize("method", ["mean", "mode", "quantile"])
def test_quest_places_trials_by_method_and_clips(method):
    q = run(quest(method=method, max_value=0.05), [Y, N, N])
    raw = {"mean": q.mean(), "mode": q.mode(), "quantile": q.quantile()}[method]
    assert q.next_level() == min(raw, 0.05)


def test_quest_stops_on_n_trials_or_interval():
    q = run(quest(n_trials=5), [Y, N, Y, N, Y])
    assert q.finished and q.next_level() is None
    with pytest.raises(ProcedureFinishedError):
        q.update(0.0, True)
    q = quest(n_trials=None, stop_interval=0.3, start_sd=0.3)
    n = 0
    while not q.finished:
        level = q.next_level()
        q = q.update(level, level > 0.1)
        n += 1
    assert q.interval_width() < 0.3
    assert 1 < n < 200


def test_quest_estimate_methods():
    q = run(quest(), [Y, N, Y, Y, N])
    assert q.estimate("mean").threshold == q.mean()
    assert q.estimate("mode").threshold == q.mode()
    assert q.estimate().threshold == q.quantile(0.5)  # default 'quantile' -> median
    assert q.estimate().sd == q.sd() > 0
    assert q.estimate().n == 5
    assert q.reversals == ()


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


def until_finished(proc, responses):
    for r in responses:
        if proc.finished:
            break
        proc = proc.update(proc.next_level(), r)
    return proc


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


@settings(max_examples=60, deadline=None)
@given(
    method=st.sampled_from(["quantile", "mean", "mode"]),
    psychometric=st.sampled_from(["weibull", "normal"]),
    responses=st.lists(st.booleans(), max_size=30),
)
def test_quest_from_history_rebuilds_the_same_state(method, psychometric, responses):
    cfg = QuestSettings(
        start_guess=0.0,
        start_sd=0.5,
        gamma=0.05,
        n_trials=25,
        method=method,
        psychometric=psychometric,
        min_value=-1.0,
        max_value=1.0,
    )
    live = until_finished(Quest(settings=cfg), responses)
    rebuilt = Quest.from_history(cfg, list(live.history))
    assert rebuilt == live
    assert rebuilt.next_level() == live.next_level()
    assert np.array_equal(rebuilt.posterior()[1], live.posterior()[1])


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
    q0 = quest()
    q1 = q0.update(0.0, True)
    assert q0.history == () and not np.array_equal(q0.posterior()[1], q1.posterior()[1])
    with pytest.raises(ValueError):
        q1.posterior()[1][0] = 1.0  # read-only


# ----------------------------------------------------------------------------- interleaving


def three_stairs():
    return {
        "C0": stair(start=0.5, n_down=1, n_reversals=2),
        "C1": stair(start=0.3, n_down=1, n_reversals=3),
        "C2": stair(start=0.4, n_down=1, n_reversals=4),
    }


def run_interleaved(inter, threshold=0.35, limit=500):
    for _ in range(limit):
        nxt = inter.next_trial()
        if nxt is None:
            return inter
        name, level = nxt
        inter = inter.update(name, level, level > threshold)
    raise AssertionError("did not finish")


def test_sequential_interleaving_is_round_robin_skipping_finished():
    done = run_interleaved(Interleaved(three_stairs(), order="sequential"))
    names = [n for n, _, _ in done.history]
    assert names[:6] == ["C0", "C1", "C2", "C0", "C1", "C2"]
    assert done.finished and all(p.finished for p in done.procedures.values())
    # C0 needs 2 reversals, so after its last trial it never appears again
    last_c0 = max(i for i, n in enumerate(names) if n == "C0")
    assert set(names[last_c0 + 1 :]) <= {"C1", "C2"}
    assert done.next_trial() is None
    with pytest.raises(ProcedureFinishedError):
        done.update("C0", 0.5, True)


def test_random_interleaving_is_deterministic_for_a_seed_and_passes_are_permutations():
    a = run_interleaved(Interleaved(three_stairs(), rng=np.random.default_rng(11)))
    b = run_interleaved(Interleaved(three_stairs(), rng=np.random.default_rng(11)))
    c = run_interleaved(Interleaved(three_stairs(), rng=np.random.default_rng(12)))
    assert a == b and a.history == b.history
    assert [n for n, _, _ in a.history] != [n for n, _, _ in c.history]
    # every pass presents each unfinished procedure exactly once
    inter = Interleaved(three_stairs(), rng=np.random.default_rng(11))
    while not inter.finished:
        running = {n for n, p in inter.procedures.items() if not p.finished}
        pass_ = inter.pending
        assert sorted(pass_) == sorted(running)
        for _ in pass_:
            name, level = inter.next_trial()
            inter = inter.update(name, level, level > 0.35)


def test_interleaving_does_not_advance_the_callers_generator():
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    run_interleaved(Interleaved(three_stairs(), rng=rng))
    assert rng.bit_generator.state == before


@pytest.mark.parametrize("order", ["sequential", "random"])
def test_interleaved_from_history_rebuilds_the_same_state(order):
    live = Interleaved(three_stairs(), order=order, rng=np.random.default_rng(3))
    for _ in range(9):
        name, level = live.next_trial()
        live = live.update(name, level, level > 0.35)
    rebuilt = Interleaved.from_history(
        three_stairs(), list(live.history), order=order, rng=np.random.default_rng(3)
    )
    assert rebuilt == live
    assert rebuilt.next_trial() == live.next_trial()
    assert rebuilt.pending == live.pending
    # continuing both gives identical runs
    assert run_interleaved(rebuilt) == run_interleaved(live)


def test_interleaved_rejects_off_schedule_trials_and_a_missing_generator():
    inter = Interleaved(three_stairs(), order="sequential")
    with pytest.raises(ParameterError, match=r"scheduled procedure 'C0' \(got name='C1'\)"):
        inter.update("C1", 0.3, True)
    with pytest.raises(ParameterError, match="'rng' must be a numpy.random.Generator"):
        Interleaved(three_stairs(), order="random")
    with pytest.raises(AttributeError, match="immutable"):
        inter._history = ()


def test_interleaved_mixes_staircases_and_quest():
    procs = {"stair": stair(n_down=1, n_reversals=3), "quest": quest(n_trials=6)}
    done = run_interleaved(Interleaved(procs, rng=np.random.default_rng(0)))
    assert done["quest"].finished and len(done["quest"].history) == 6
    assert set(done.estimates()) == {"stair", "quest"}


# ----------------------------------------------------------------------------- settings / config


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
    with pytest.raises(ParameterError, match=r"'p_threshold' must lie strictly between"):
        QuestSettings(start_guess=0.0, start_sd=1.0, gamma=0.5, p_threshold=0.4, n_trials=10)
    with pytest.raises(ParameterError, match="at least one of 'n_trials' and 'stop_interval'"):
        QuestSettings(start_guess=0.0, start_sd=1.0, gamma=0.0)


def test_settings_are_frozen_and_normalised():
    cfg = StaircaseSettings(start=1, step_sizes=[0.1, 0.05], step_type="lin", n_reversals=4)
    assert cfg.step_sizes == (0.1, 0.05) and isinstance(cfg.start, float)
    assert StaircaseSettings(start=0.3, step_sizes=0.1, step_type="lin").step_sizes == (0.1,)
    with pytest.raises(AttributeError):
        cfg.start = 2.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        StaircaseSettings(0.3, (0.1,), "lin")  # type: ignore[misc]  # keyword-only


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


def test_quest_prior_statistics_match_the_gaussian_prior():
    # Before any trial the posterior is the N(start_guess, start_sd) prior on the grid: the
    # Psychtoolbox quantile interpolation maps each cumulative sum to its own grid point,
    # about half a grain low: quantiles lie within one grain below the Gaussian's.
    q = quest(start_guess=0.2, start_sd=0.3)
    for p, z in [(0.05, -1.6448536269514722), (0.5, 0.0), (0.95, 1.6448536269514722)]:
        assert -q.settings.grain < q.quantile(p) - (0.2 + z * 0.3) <= 0.0
    assert q.mean() == pytest.approx(0.2, abs=1e-12)
    assert q.sd() == pytest.approx(0.3, rel=1e-9)
    assert q.mode() == pytest.approx(0.2, abs=1e-12)
    assert 0.0 < q.settings.quantile_order < 1.0
