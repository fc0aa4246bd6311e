"""Within-subject inference across conditions beside the GLMM: omnibus test, pairwise tests,
GEE logistic model.

The participant is the unit of replication (the paper: 10 participants x 10 presentations),
and the report's primary test is the mixed model's (:mod:`analysis.mixed_model`). Here: the
Wilcoxon signed-rank test on the participants' success rates per pair, with its effect sizes,
the robust non-parametric check at the participant level; and, when the design is balanced
(every participant saw every condition equally often), the per-presentation statistics on
trials matched by participant and repetition, Cochran's Q across conditions and the exact
McNemar test per pair. Those count the presentations as independent, which they are not
(ten of them come from each person), so they describe the presentations and test nothing
about people. When the design is not balanced, the omnibus test is Friedman's on the rates.
The report passes the stimulus conditions only: a catch trial's success is a correct
rejection, a stimulus trial's a hit, and the two are not compared as successes.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import statsmodels.api as sm
from scipy import stats
from statsmodels.stats.contingency_tables import cochrans_q, mcnemar

from analysis.stats import (
    holm,
    mean_t_interval,
    rank_biserial,
    rank_biserial_interval,
    signed_rank_test,
)
from analysis.table import rate_matrix

COCHRAN = "Cochran's Q"
FRIEDMAN = "Friedman"
MCNEMAR = "exact McNemar"
WILCOXON = "Wilcoxon signed-rank"


def is_balanced(
    rates: pd.DataFrame, participants: Sequence[str], conditions: Sequence[str]
) -> bool:
    """Every participant saw every condition, and all equally often."""
    counts = rates.pivot(index="participant", columns="condition", values="trials")
    counts = counts.reindex(index=list(participants), columns=list(conditions))
    values = counts.to_numpy(float)
    return bool(np.isfinite(values).all() and (values == values.flat[0]).all())


@dataclass(frozen=True, kw_only=True)
class OmnibusResult:
    """A test of "all conditions have the same success rate", within participants."""

    method: str | None  # COCHRAN, FRIEDMAN, or None when not computed
    reason: str  # why this method, or why none
    statistic: float
    df: int | None
    p_value: float
    n_blocks: int  # participant x repetition blocks (Cochran) or participants (Friedman)
    n_excluded_participants: int  # without every condition (Friedman only)
    effect_size_name: str | None
    effect_size: float


def omnibus_test(
    trials: pd.DataFrame,
    rates: pd.DataFrame,
    participants: Sequence[str],
    conditions: Sequence[str],
) -> OmnibusResult:
    """Cochran's Q on matched binary successes if balanced, else Friedman on success rates.

    Effect sizes: eta^2_Q = Q / (b (k - 1)) for Cochran (Serlin et al. 1982), Kendall's
    W = chi^2_F / (n (k - 1)) for Friedman. If no block varies across conditions the statistic
    is 0 and p = 1 (the formulas are 0/0): nothing distinguishes the conditions.
    """
    k = len(conditions)
    if k < 2:
        return _no_omnibus("needs at least two conditions")
    if is_balanced(rates, participants, conditions):
        blocks = trials.pivot_table(
            index=["participant", "repetition"],
            columns="condition",
            values="success",
            aggfunc="first",
        ).reindex(columns=list(conditions))
        x = blocks.to_numpy(dtype=float)
        reason = "balanced design: trials matched by participant x repetition"
        if x.shape[0] < 2:
            return _no_omnibus("needs at least two participant x repetition blocks")
        if np.all(x.min(axis=1) == x.max(axis=1)):
            statistic, p_value = 0.0, 1.0
            reason += "; no block differs across conditions"
        else:
            result = cochrans_q(x)
            statistic, p_value = float(result.statistic), float(result.pvalue)
        return OmnibusResult(
            method=COCHRAN,
            reason=reason,
            statistic=statistic,
            df=k - 1,
            p_value=p_value,
            n_blocks=int(x.shape[0]),
            n_excluded_participants=0,
            effect_size_name="eta^2_Q",
            effect_size=statistic / (x.shape[0] * (k - 1)),
        )

    matrix = rate_matrix(rates, conditions)
    complete = matrix.dropna()
    n_excluded = len(matrix) - len(complete)
    reason = "unequal trial counts across participants or conditions: participants' success rates"
    if k < 3:
        return _no_omnibus(
            f"{reason}; Friedman needs three or more conditions, and with two the pairwise "
            "Wilcoxon test is the omnibus test"
        )
    if len(complete) < 2:
        return _no_omnibus(f"{reason}; fewer than two participants have every condition")
    x = complete.to_numpy(float)
    if np.all(x.min(axis=1) == x.max(axis=1)):
        statistic, p_value = 0.0, 1.0
        reason += "; no participant's rate differs across conditions"
    else:
        result = stats.friedmanchisquare(*x.T)
        statistic, p_value = float(result.statistic), float(result.pvalue)
    if n_excluded:
        reason += f"; {n_excluded} participant(s) without every condition left out"
    return OmnibusResult(
        method=FRIEDMAN,
        reason=reason,
        statistic=statistic,
        df=k - 1,
        p_value=p_value,
        n_blocks=int(x.shape[0]),
        n_excluded_participants=n_excluded,
        effect_size_name="Kendall's W",
        effect_size=statistic / (x.shape[0] * (k - 1)),
    )


def _no_omnibus(reason: str) -> OmnibusResult:
    return OmnibusResult(
        method=None,
        reason=reason,
        statistic=np.nan,
        df=None,
        p_value=np.nan,
        n_blocks=0,
        n_excluded_participants=0,
        effect_size_name=None,
        effect_size=np.nan,
    )


PAIRWISE_COLUMNS = (
    "condition_a",
    "condition_b",
    "n_participants",
    "mean_rate_a",
    "mean_rate_b",
    "mean_difference",
    "mean_difference_ci_low",
    "mean_difference_ci_high",
    "wilcoxon_statistic",
    "wilcoxon_method",
    "wilcoxon_p",
    "wilcoxon_p_holm",
    "rank_biserial",
    "rank_biserial_ci_low",
    "rank_biserial_ci_high",
    "mcnemar_n_blocks",
    "mcnemar_a_only",
    "mcnemar_b_only",
    "mcnemar_p",
    "mcnemar_p_holm",
)


def pairwise_tests(
    trials: pd.DataFrame,
    rates: pd.DataFrame,
    conditions: Sequence[str],
    *,
    balanced: bool,
    rng: np.random.Generator,
    n_bootstrap: int = 2000,
) -> pd.DataFrame:
    """Every pair of conditions (``PAIRWISE_COLUMNS``), Holm-corrected within each test family.

    Per pair, on the participants who saw both: the paired mean difference of success rates
    (a - b) with its t interval, the Wilcoxon signed-rank test with the matched-pairs
    rank-biserial r and its percentile bootstrap interval over participants and, if the design
    is balanced, the exact McNemar test on trials matched by participant x repetition (a
    per-presentation statistic: module docstring).
    """
    matrix = rate_matrix(rates, conditions)
    blocks = None
    if balanced:
        blocks = trials.pivot_table(
            index=["participant", "repetition"],
            columns="condition",
            values="success",
            aggfunc="first",
        )
    rows = []
    for a, b in itertools.combinations(conditions, 2):
        pair = matrix[[a, b]].dropna()
        differences = (pair[a] - pair[b]).to_numpy(float)
        difference = mean_t_interval(differences)
        signed_rank = signed_rank_test(pair[a].to_numpy(float), pair[b].to_numpy(float))
        r_low, r_high = rank_biserial_interval(differences, rng=rng, n_bootstrap=n_bootstrap)
        row = {
            "condition_a": a,
            "condition_b": b,
            "n_participants": len(pair),
            "mean_rate_a": float(pair[a].mean()) if len(pair) else np.nan,
            "mean_rate_b": float(pair[b].mean()) if len(pair) else np.nan,
            "mean_difference": difference.mean,
            "mean_difference_ci_low": difference.low,
            "mean_difference_ci_high": difference.high,
            "wilcoxon_statistic": signed_rank.statistic,
            "wilcoxon_method": signed_rank.method,
            "wilcoxon_p": signed_rank.p_value if len(pair) else np.nan,
            "rank_biserial": float(rank_biserial(differences)) if len(pair) else np.nan,
            "rank_biserial_ci_low": r_low,
            "rank_biserial_ci_high": r_high,
            "mcnemar_n_blocks": 0,
            "mcnemar_a_only": 0,
            "mcnemar_b_only": 0,
            "mcnemar_p": np.nan,
        }
        if blocks is not None:
            x = blocks[[a, b]].to_numpy(dtype=bool)
            a_only = int((x[:, 0] & ~x[:, 1]).sum())
            b_only = int((~x[:, 0] & x[:, 1]).sum())
            both = int((x[:, 0] & x[:, 1]).sum())
            neither = int((~x[:, 0] & ~x[:, 1]).sum())
            table = np.array([[both, a_only], [b_only, neither]])
            row.update(
                mcnemar_n_blocks=int(x.shape[0]),
                mcnemar_a_only=a_only,
                mcnemar_b_only=b_only,
                mcnemar_p=float(mcnemar(table, exact=True).pvalue),
            )
        rows.append(row)
    table = pd.DataFrame(rows, columns=[c for c in PAIRWISE_COLUMNS if not c.endswith("_holm")])
    table["wilcoxon_p_holm"] = holm(table["wilcoxon_p"].to_numpy(float))
    table["mcnemar_p_holm"] = holm(table["mcnemar_p"].to_numpy(float))
    return table.loc[:, list(PAIRWISE_COLUMNS)]


@dataclass(frozen=True, kw_only=True)
class OddsRatio:
    """exp of one GEE coefficient, with its Wald interval from the robust covariance."""

    term: str
    odds_ratio: float
    ci_low: float
    ci_high: float
    p_value: float
    coefficient: float
    std_error: float


@dataclass(frozen=True, kw_only=True)
class GeeResult:
    """``response_yes ~ C(condition)``, Binomial/logit, exchangeable within participant."""

    computed: bool
    reason: str
    formula: str
    reference: str | None
    n_observations: int
    n_clusters: int
    working_correlation: float
    terms: tuple[OddsRatio, ...]
    fit_warnings: tuple[str, ...]


def gee_logistic(
    trials: pd.DataFrame, conditions: Sequence[str], catch_conditions: Sequence[str]
) -> GeeResult:
    """Odds of answering "yes" in each condition relative to the reference condition.

    The reference is the first catch condition (so each odds ratio says how much a stimulus
    raises "yes" over the false-alarm level), else the first condition. The intercept's odds
    ratio is the reference's odds of "yes". Robust (sandwich) standard errors, as GEE intends;
    with few participants they are optimistic, so the number of clusters is reported.
    """
    reference = catch_conditions[0] if catch_conditions else (conditions[0] if conditions else None)
    others = [c for c in conditions if c != reference]
    formula = (
        f"response_yes ~ C(condition, Treatment(reference={reference!r}))"
        if reference is not None
        else "response_yes ~ C(condition)"
    )
    n_clusters = int(trials["participant"].nunique())

    def skipped(reason: str) -> GeeResult:
        return GeeResult(
            computed=False,
            reason=reason,
            formula=formula,
            reference=reference,
            n_observations=len(trials),
            n_clusters=n_clusters,
            working_correlation=np.nan,
            terms=(),
            fit_warnings=(),
        )

    if not others:
        return skipped("needs at least two conditions")
    if n_clusters < 2:
        return skipped("needs at least two participants (clusters) for robust standard errors")
    yes_rate = trials.groupby("condition")["response_yes"].mean()
    separated = [c for c in conditions if yes_rate[c] in (0.0, 1.0)]
    if separated:
        listed = ", ".join(f"{c} ({100 * yes_rate[c]:.0f} % yes)" for c in separated)
        return skipped(
            f"not estimable: every response in {listed} is the same, so its log-odds are "
            "infinite (complete separation)"
        )

    condition = trials["condition"].to_numpy()
    names = ["Intercept"] + [f"C(condition)[T.{c}]" for c in others]
    exog = np.column_stack(
        [np.ones(len(trials))] + [(condition == c).astype(float) for c in others]
    )
    model = sm.GEE(
        trials["response_yes"].to_numpy(float),
        exog,
        groups=trials["participant"].to_numpy(),
        family=sm.families.Binomial(),
        cov_struct=sm.cov_struct.Exchangeable(),
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = model.fit()
        except (np.linalg.LinAlgError, ValueError) as exc:
            return skipped(f"fit failed: {exc}")
    params = np.asarray(result.params, dtype=float)
    std_error = np.asarray(result.bse, dtype=float)
    ci = np.asarray(result.conf_int(), dtype=float)
    p_values = np.asarray(result.pvalues, dtype=float)
    terms = tuple(
        OddsRatio(
            term=name,
            odds_ratio=float(np.exp(params[i])),
            ci_low=float(np.exp(ci[i, 0])),
            ci_high=float(np.exp(ci[i, 1])),
            p_value=float(p_values[i]),
            coefficient=float(params[i]),
            std_error=float(std_error[i]),
        )
        for i, name in enumerate(names)
    )
    messages = tuple(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
    return GeeResult(
        computed=True,
        reason=f"reference condition {reference}",
        formula=formula,
        reference=reference,
        n_observations=len(trials),
        n_clusters=n_clusters,
        working_correlation=float(np.ravel(model.cov_struct.dep_params)[0]),
        terms=terms,
        fit_warnings=messages,
    )
