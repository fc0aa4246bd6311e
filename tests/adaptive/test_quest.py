"""Tests of psychoclick.adaptive.quest: the psychometric function, the posterior,
trial placement, stop rules, convergence, replay and settings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from adaptive.support import N, Y, quest, run, until_finished
from hypothesis import given, settings
from hypothesis import strategies as st

from psychoclick.adaptive import ProcedureFinishedError, Quest, QuestSettings, p_yes
from psychoclick.errors import ParameterError

# ----------------------------------------------------------------------------- convergence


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


def test_quest_interval_is_the_central_posterior_interval():
    q = run(quest(), [Y, N, Y, Y, N])
    assert q.interval(0.95) == (q.quantile((1 - 0.95) / 2), q.quantile(1 - (1 - 0.95) / 2))
    assert q.interval(0.9) == pytest.approx((q.quantile(0.05), q.quantile(0.95)))
    with pytest.raises(ParameterError, match=r"'confidence' must be in \(0, 1\)"):
        q.interval(0.0)


# ----------------------------------------------------------------------------- from_history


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


def test_update_returns_a_new_state_and_leaves_the_old_one_alone():
    q0 = quest()
    q1 = q0.update(0.0, True)
    assert q0.history == () and not np.array_equal(q0.posterior()[1], q1.posterior()[1])
    with pytest.raises(ValueError):
        q1.posterior()[1][0] = 1.0  # read-only


# ----------------------------------------------------------------------------- settings


def test_settings_messages_name_the_field_rule_and_value():
    with pytest.raises(ParameterError, match=r"'p_threshold' must lie strictly between"):
        QuestSettings(start_guess=0.0, start_sd=1.0, gamma=0.5, p_threshold=0.4, n_trials=10)
    with pytest.raises(ParameterError, match="at least one of 'n_trials' and 'stop_interval'"):
        QuestSettings(start_guess=0.0, start_sd=1.0, gamma=0.0)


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
