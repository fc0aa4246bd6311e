"""Omnibus, pairwise and GEE inference against direct scipy / statsmodels calls."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
import statsmodels.formula.api as smf
from scipy import stats
from statsmodels.stats.contingency_tables import cochrans_q, mcnemar
from statsmodels.stats.multitest import multipletests

from analysis.inference import (
    COCHRAN,
    FRIEDMAN,
    gee_logistic,
    is_balanced,
    omnibus_test,
    pairwise_tests,
)
from analysis.table import participant_rates

CONDITIONS = ("C0", "C1", "C2")


def _trials_from_blocks(success: np.ndarray, participants: list[str]) -> pd.DataFrame:
    """success[block, condition] with blocks = participant x repetition, in that order."""
    n_blocks = success.shape[0]
    repetitions = n_blocks // len(participants)
    rows = []
    for block in range(n_blocks):
        for j, condition in enumerate(CONDITIONS):
            is_catch = condition == "C0"
            ok = bool(success[block, j])
            rows.append(
                {
                    "participant": participants[block // repetitions],
                    "repetition": block % repetitions,
                    "condition": condition,
                    "is_catch": is_catch,
                    "success": ok,
                    "response_yes": ok != is_catch,
                }
            )
    return pd.DataFrame(rows)


@pytest.fixture
def balanced() -> tuple[np.ndarray, pd.DataFrame, list[str]]:
    rng = np.random.default_rng(7)
    participants = [f"P{i}" for i in range(1, 9)]
    p_success = np.array([0.95, 0.9, 0.35])
    success = rng.random((8 * 10, 3)) < p_success
    return success, _trials_from_blocks(success, participants), participants


def test_balanced_design_uses_cochrans_q_on_matched_blocks(balanced) -> None:
    success, trials, participants = balanced
    rates = participant_rates(trials, CONDITIONS)
    assert is_balanced(rates, participants, CONDITIONS)
    result = omnibus_test(trials, rates, participants, CONDITIONS)
    expected = cochrans_q(success.astype(int))
    assert result.method == COCHRAN
    assert result.statistic == pytest.approx(expected.statistic)
    assert result.p_value == pytest.approx(expected.pvalue)
    assert (result.df, result.n_blocks) == (2, 80)
    assert result.effect_size == pytest.approx(expected.statistic / (80 * 2))


def test_pairwise_mcnemar_and_wilcoxon_match_direct_calls(balanced) -> None:
    success, trials, participants = balanced
    rates = participant_rates(trials, CONDITIONS)
    table = pairwise_tests(
        trials, rates, CONDITIONS, balanced=True, rng=np.random.default_rng(0), n_bootstrap=200
    )
    assert list(zip(table["condition_a"], table["condition_b"], strict=True)) == [
        ("C0", "C1"),
        ("C0", "C2"),
        ("C1", "C2"),
    ]
    assert "primary_test" not in table  # the GLMM is primary (analysis.mixed_model)
    per_participant = success.reshape(8, 10, 3).mean(axis=1)
    p_mcnemar, p_wilcoxon = [], []
    for (i, j), row in zip([(0, 1), (0, 2), (1, 2)], table.itertuples(), strict=True):
        a, b = success[:, i], success[:, j]
        contingency = [[np.sum(a & b), np.sum(a & ~b)], [np.sum(~a & b), np.sum(~a & ~b)]]
        p_mcnemar.append(mcnemar(np.array(contingency), exact=True).pvalue)
        assert row.mcnemar_p == pytest.approx(p_mcnemar[-1])
        assert (row.mcnemar_a_only, row.mcnemar_b_only) == (np.sum(a & ~b), np.sum(~a & b))
        d = per_participant[:, i] - per_participant[:, j]
        p_wilcoxon.append(stats.wilcoxon(per_participant[:, i], per_participant[:, j]).pvalue)
        assert row.wilcoxon_p == pytest.approx(p_wilcoxon[-1])
        assert row.mean_difference == pytest.approx(d.mean())
        low, high = stats.t.interval(0.95, 7, loc=d.mean(), scale=stats.sem(d))
        assert (row.mean_difference_ci_low, row.mean_difference_ci_high) == pytest.approx(
            (low, high)
        )
    assert table["mcnemar_p_holm"].to_numpy() == pytest.approx(
        multipletests(p_mcnemar, method="holm")[1]
    )
    assert table["wilcoxon_p_holm"].to_numpy() == pytest.approx(
        multipletests(p_wilcoxon, method="holm")[1]
    )


def test_unequal_counts_use_friedman_on_rates(balanced) -> None:
    success, trials, participants = balanced
    trials = trials.drop(index=trials.index[(trials["participant"] == "P1")][:1])  # one trial less
    rates = participant_rates(trials, CONDITIONS)
    assert not is_balanced(rates, participants, CONDITIONS)
    result = omnibus_test(trials, rates, participants, CONDITIONS)
    matrix = rates.pivot(index="participant", columns="condition", values="success_rate")
    expected = stats.friedmanchisquare(*(matrix[c] for c in CONDITIONS))
    assert result.method == FRIEDMAN
    assert result.statistic == pytest.approx(expected.statistic)
    assert result.p_value == pytest.approx(expected.pvalue)
    assert result.effect_size == pytest.approx(expected.statistic / (8 * 2))
    table = pairwise_tests(
        trials, rates, CONDITIONS, balanced=False, rng=np.random.default_rng(0), n_bootstrap=50
    )
    assert table["mcnemar_p"].isna().all()
    assert table["mcnemar_p"].isna().all()


def test_missing_condition_for_one_participant_is_left_out_of_friedman(balanced) -> None:
    _, trials, participants = balanced
    trials = trials[~((trials["participant"] == "P2") & (trials["condition"] == "C2"))]
    rates = participant_rates(trials, CONDITIONS)
    result = omnibus_test(trials, rates, participants, CONDITIONS)
    assert result.method == FRIEDMAN
    assert result.n_excluded_participants == 1 and result.n_blocks == 7
    table = pairwise_tests(
        trials, rates, CONDITIONS, balanced=False, rng=np.random.default_rng(0), n_bootstrap=50
    )
    assert list(table["n_participants"]) == [8, 7, 7]


def test_identical_conditions_give_p_one() -> None:
    success = np.ones((20, 3), dtype=bool)  # everyone always right
    trials = _trials_from_blocks(success, ["P1", "P2"])
    rates = participant_rates(trials, CONDITIONS)
    result = omnibus_test(trials, rates, ["P1", "P2"], CONDITIONS)
    assert (result.statistic, result.p_value) == (0.0, 1.0)
    table = pairwise_tests(
        trials, rates, CONDITIONS, balanced=True, rng=np.random.default_rng(0), n_bootstrap=50
    )
    assert (table["wilcoxon_p"] == 1.0).all() and (table["mcnemar_p"] == 1.0).all()


def test_gee_matches_the_statsmodels_formula_fit(balanced) -> None:
    _, trials, _ = balanced
    result = gee_logistic(trials, CONDITIONS, ["C0"])
    assert result.computed, result.reason
    data = trials.assign(response_yes=trials["response_yes"].astype(float))
    direct = smf.gee(
        "response_yes ~ C(condition, Treatment(reference='C0'))",
        groups="participant",
        data=data,
        family=sm.families.Binomial(),
        cov_struct=sm.cov_struct.Exchangeable(),
    ).fit()
    assert [t.coefficient for t in result.terms] == pytest.approx(list(direct.params), rel=1e-6)
    assert [t.std_error for t in result.terms] == pytest.approx(list(direct.bse), rel=1e-6)
    ci = np.exp(direct.conf_int().to_numpy())
    assert [t.ci_low for t in result.terms] == pytest.approx(list(ci[:, 0]), rel=1e-6)
    assert [t.odds_ratio for t in result.terms] == pytest.approx(
        list(np.exp(direct.params)), rel=1e-6
    )
    assert result.reference == "C0" and result.n_clusters == 8


def test_gee_is_skipped_with_a_reason_when_not_estimable(balanced) -> None:
    _, trials, _ = balanced
    one = trials[trials["participant"] == "P1"]
    assert not gee_logistic(one, CONDITIONS, ["C0"]).computed
    separated = trials.copy()
    catch = separated["condition"] == "C0"
    separated.loc[catch, "response_yes"] = False  # no false alarm at all
    result = gee_logistic(separated, CONDITIONS, ["C0"])
    assert not result.computed and "separation" in result.reason
