"""The report's primary between-condition inference: a binomial GLMM of 'yes' on the
stimulus conditions, with participants as random effects (Moscatelli et al. 2012).

What is modelled. P('yes') per stimulus condition: for a stimulus trial 'yes' is a hit, the
success the paper counts. The catch condition(s) are left out: their 'yes' is a false alarm,
not a success of the same kind (a correct rejection is), and they enter through signal
detection (the false-alarm rate, d' and c; :mod:`analysis.sdt`). So the contrasts are among
stimulus conditions (C1 vs C2 for the paper), and Holm runs over those pairs only.

The model, in lme4's notation, with the conditions in the protocol's order and the first
stimulus condition as the reference (treatment coding):

* ``yes ~ condition + (1 | participant)``: a random intercept per participant (each person's
  overall tendency to feel the stimuli), fitted by adaptive Gauss-Hermite quadrature with
  :data:`N_AGQ` points;
* ``yes ~ condition + (1 + condition | participant)``: also random condition effects (the
  difference between conditions varies from person to person), Laplace (lme4 has no
  quadrature for vector random effects).

Which random structure. Both are fitted by Laplace; the random condition effects are kept
where the data support them: the slope model's fit is not singular and its likelihood-ratio
test against the intercept model has p < :data:`SLOPE_ALPHA` (Matuschek et al. 2017's
alpha_LRT = 0.2, which trades type I error against power better than keeping or dropping
slopes always). The choice, the test and any singular fit are reported.

The tests. Each pair of stimulus conditions: the likelihood-ratio test of equal log-odds
(the model refitted with the two merged, same random structure), Holm over the pairs; the
condition effect as a whole: the likelihood-ratio test against ``yes ~ 1`` with the same
random structure. Wald z and its interval beside each estimate, and profile-likelihood
intervals for the fixed effects. The likelihood ratio is the primary test because a
near-ceiling condition (a stimulus felt on nearly every trial) inflates a Wald standard
error (Hauck and Donner 1977) and, when every trial is 'yes', makes the estimate infinite
(complete separation) while the likelihood ratio stays finite.

:func:`condition_tests` computes the tests on a batch of data sets (a power analysis fits
thousands), and :func:`analyse_conditions` everything the report prints on one.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from analysis import glmm
from analysis.stats import holm

#: quadrature points of the random-intercept model (its log-likelihood changes by < 1e-9 from
#: 11 points on for the paper's data; 15 leaves a margin for a larger variance)
N_AGQ = 15
#: keep the random condition effects where their likelihood-ratio p is below this
SLOPE_ALPHA = 0.2
INTERCEPT = "(Intercept)"
INTERCEPT_ONLY = "intercept"
SLOPES = "slopes"
GLMM_COLUMNS = ("term", "estimate", "std_error", "z_value", "p_value", "ci_low", "ci_high",
                "method", "wald_ci_low", "wald_ci_high")


def term_name(condition: str) -> str:
    """lme4's name of a treatment-coded condition effect."""
    return f"condition{condition}"


@dataclass(frozen=True, kw_only=True)
class Counts:
    """'yes' counts and trials per participant and stimulus condition, a batch of data sets:
    (B, P, K); n = 0 where a participant has no trial of a condition."""

    yes: np.ndarray
    n: np.ndarray
    conditions: tuple[str, ...]

    @classmethod
    def from_trials(cls, trials: pd.DataFrame, conditions: Sequence[str],
                    participants: Sequence[str]) -> Counts:
        stimulus = trials[trials["condition"].isin(conditions)]
        grouped = stimulus.groupby(["participant", "condition"])["response_yes"]
        yes = grouped.sum().unstack().reindex(index=list(participants), columns=list(conditions))
        n = grouped.size().unstack().reindex(index=list(participants), columns=list(conditions))
        return cls(yes=yes.fillna(0).to_numpy(float)[None], n=n.fillna(0).to_numpy(float)[None],
                   conditions=tuple(conditions))


def cells(counts: Counts, *, slopes: bool) -> glmm.Cells:
    """The treatment-coded design: the intercept is the first condition's log-odds, each
    other condition's coefficient its difference from it."""
    k = len(counts.conditions)
    x = np.zeros((k, k))
    x[:, 0] = 1.0
    x[np.arange(1, k), np.arange(1, k)] = 1.0
    names = (INTERCEPT, *(term_name(c) for c in counts.conditions[1:]))
    z = x if slopes else np.ones((k, 1))
    return glmm.Cells(y=counts.yes, n=counts.n, x=x, z=z, fixed_names=names,
                      random_names=names if slopes else (INTERCEPT,))


def pairs(conditions: Sequence[str]) -> list[tuple[str, str]]:
    return list(itertools.combinations(conditions, 2))


def formula(conditions: Sequence[str], structure: str) -> str:
    random = "(1 + condition | participant)" if structure == SLOPES else "(1 | participant)"
    fixed = "condition" if len(conditions) > 1 else "1"
    return f"yes ~ {fixed} + {random}"


@dataclass(frozen=True, kw_only=True)
class ConditionTests:
    """The report's GLMM tests on a batch: arrays over the batch (B,) or (B, pairs)."""

    structure: np.ndarray  # INTERCEPT_ONLY or SLOPES
    slope_statistic: np.ndarray  # LRT of the random condition effects (Laplace)
    slope_p: np.ndarray
    slope_singular: np.ndarray
    intercept_singular: np.ndarray
    pair_statistic: np.ndarray  # (B, pairs)
    pair_p: np.ndarray
    pair_p_holm: np.ndarray
    omnibus_statistic: np.ndarray
    omnibus_p: np.ndarray
    separated: np.ndarray  # (B, K): a condition whose trials are all 'yes' or all 'no'


@dataclass(frozen=True, kw_only=True)
class _Fitted:
    deviance: np.ndarray  # (B,)
    singular: np.ndarray  # (B,)
    converged: np.ndarray  # (B,)


def _fit_grouped(counts: Counts, groups: Sequence[Sequence[int]], rows: np.ndarray, *,
                 slopes: bool, n_agq: int) -> _Fitted:
    """The model whose conditions in each group share one log-odds, on data sets ``rows``.

    A group whose trials are all 'yes' (or all 'no') in a data set is separated: its
    log-odds' maximum-likelihood estimate is infinite, where its trials contribute nothing
    to the deviance, and the supremum of the likelihood is the model of the other groups
    (with their random effects: a Gaussian's margin is Gaussian). So each data set is fitted
    without its separated groups, which is that supremum, instead of walking its estimates
    off to infinity (and is what the likelihood-ratio tests need)."""
    yes, n = counts.yes[rows], counts.n[rows]
    total_yes = np.stack([yes[..., list(g)].sum((-1, -2)) for g in groups], -1)
    total_n = np.stack([n[..., list(g)].sum((-1, -2)) for g in groups], -1)
    separated = (total_n > 0) & ((total_yes == 0) | (total_yes == total_n))
    deviance = np.zeros(len(rows))
    singular = np.zeros(len(rows), dtype=bool)
    converged = np.ones(len(rows), dtype=bool)
    patterns, inverse = np.unique(separated, axis=0, return_inverse=True)
    for k, pattern in enumerate(patterns):
        idx = np.flatnonzero(inverse.ravel() == k)
        kept_groups = [list(g) for g, s in zip(groups, pattern, strict=True) if not s]
        if not kept_groups:
            continue  # every group separated: the saturated model, deviance 0
        kept = sorted(c for g in kept_groups for c in g)
        x = np.zeros((len(kept), len(kept_groups)))
        for j, g in enumerate(kept_groups):
            x[[kept.index(c) for c in g], j] = 1.0
        if slopes and len(kept) > 1:
            z = np.zeros((len(kept), len(kept)))
            z[:, 0] = 1.0
            z[np.arange(1, len(kept)), np.arange(1, len(kept))] = 1.0
        else:
            z = np.ones((len(kept), 1))
        model = glmm.Cells(y=yes[idx][..., kept], n=n[idx][..., kept], x=x, z=z,
                           fixed_names=tuple(f"group{j}" for j in range(len(kept_groups))),
                           random_names=tuple(f"re{j}" for j in range(z.shape[1])))
        fitted = glmm.fit(model, n_agq if z.shape[1] == 1 else 1)
        deviance[idx], singular[idx] = fitted.deviance, fitted.singular
        converged[idx] = fitted.converged
    return _Fitted(deviance=deviance, singular=singular, converged=converged)


def condition_tests(counts: Counts) -> ConditionTests:
    """Random-structure choice, pairwise and omnibus likelihood-ratio tests, per data set
    (each a pure function of its own counts, whatever the batch)."""
    k = len(counts.conditions)
    batch = counts.yes.shape[0]
    every = np.arange(batch)
    family = list(itertools.combinations(range(k), 2))
    total_yes, total_n = counts.yes.sum(1), counts.n.sum(1)
    separated = (total_n > 0) & ((total_yes == 0) | (total_yes == total_n))
    each = [[c] for c in range(k)]
    laplace = _fit_grouped(counts, each, every, slopes=False, n_agq=1)
    structure = np.full(batch, INTERCEPT_ONLY, dtype=object)
    slope_stat = np.full(batch, np.nan)
    slope_p = np.full(batch, np.nan)
    slope_singular = np.zeros(batch, dtype=bool)
    slope_fit = None
    if k >= 2:
        slope_fit = _fit_grouped(counts, each, every, slopes=True, n_agq=1)
        slope_stat = np.maximum(laplace.deviance - slope_fit.deviance, 0.0)
        slope_p = stats.chi2.sf(slope_stat, glmm.n_theta(k) - 1)
        slope_singular = slope_fit.singular
        keep = slope_fit.converged & ~slope_singular & (slope_p < SLOPE_ALPHA)
        structure[keep] = SLOPES
    pair_stat = np.full((batch, len(family)), np.nan)
    omnibus_stat = np.full(batch, np.nan)
    for name in (INTERCEPT_ONLY, SLOPES):
        chosen = np.flatnonzero(structure == name)
        if not len(chosen):
            continue
        slopes = name == SLOPES
        n_agq = 1 if slopes else N_AGQ
        if slopes:
            best = slope_fit.deviance[chosen]
        else:
            best = _fit_grouped(counts, each, chosen, slopes=False, n_agq=n_agq).deviance
        for j, (a, b) in enumerate(family):
            groups = [[a, b]] + [[c] for c in range(k) if c not in (a, b)]
            null = _fit_grouped(counts, groups, chosen, slopes=slopes, n_agq=n_agq)
            pair_stat[chosen, j] = np.maximum(null.deviance - best, 0.0)
        if k >= 2:
            null = _fit_grouped(counts, [list(range(k))], chosen, slopes=slopes, n_agq=n_agq)
            omnibus_stat[chosen] = np.maximum(null.deviance - best, 0.0)
    pair_p = stats.chi2.sf(pair_stat, 1)
    return ConditionTests(
        structure=structure, slope_statistic=slope_stat, slope_p=slope_p,
        slope_singular=slope_singular, intercept_singular=laplace.singular,
        pair_statistic=pair_stat, pair_p=pair_p, pair_p_holm=holm_rows(pair_p),
        omnibus_statistic=omnibus_stat, omnibus_p=stats.chi2.sf(omnibus_stat, max(k - 1, 1)),
        separated=separated,
    )


def holm_rows(p: np.ndarray) -> np.ndarray:
    """Holm's adjusted p-values of each row of ``p`` (B, m), by statsmodels' arithmetic
    (sorted p times m, m - 1, ..., running maximum, clipped at 1); a row with a NaN goes
    through :func:`analysis.stats.holm` (NaN stays NaN)."""
    p = np.asarray(p, dtype=float)
    out = np.full(p.shape, np.nan)
    if p.shape[-1] == 0:
        return out
    finite = np.isfinite(p).all(-1)
    order = np.argsort(p[finite], axis=-1, kind="mergesort")
    ranked = np.take_along_axis(p[finite], order, -1) * np.arange(p.shape[-1], 0, -1)
    ranked = np.minimum(np.maximum.accumulate(ranked, axis=-1), 1.0)
    done = np.empty_like(ranked)
    np.put_along_axis(done, order, ranked, -1)
    out[finite] = done
    for r in np.flatnonzero(~finite):
        out[r] = holm(p[r])
    return out


def analyse_conditions(trials: pd.DataFrame, conditions: Sequence[str],
                       catch_conditions: Sequence[str], participants: Sequence[str], *,
                       confidence: float = 0.95) -> dict:
    """Everything the report shows of the GLMM (JSON-safe; ``stats.json``'s ``glmm``)."""
    stimulus = [c for c in conditions if c not in catch_conditions]
    present = [p for p in participants
               if p in set(trials.loc[trials["condition"].isin(stimulus), "participant"])]
    base = {
        "computed": False, "conditions": stimulus, "reference": stimulus[0] if stimulus else None,
        "catch_conditions": list(catch_conditions), "confidence": confidence,
        "n_participants": len(present),
        "n_observations": int(trials["condition"].isin(stimulus).sum()),
    }
    if not stimulus:
        return base | {"reason": "no stimulus condition: nothing for a model of 'yes' on stimuli"}
    if len(present) < 2:
        return base | {"reason": "needs at least two participants: a random effect's variance "
                                 "is not estimable from one"}
    counts = Counts.from_trials(trials, stimulus, present)
    tests = condition_tests(counts)
    chosen = str(tests.structure[0])
    z_crit = stats.norm.ppf(0.5 + confidence / 2)
    separated = [c for c, s in zip(stimulus, tests.separated[0], strict=True) if s]
    # the estimates: the chosen model on the conditions that are not separated (module
    # docstring); a separated condition's log-odds are infinite
    kept = [c for c in stimulus if c not in separated]
    if not kept:
        return base | {"reason": f"every stimulus condition is separated (all its trials "
                                 f"have the same answer): {', '.join(separated)}",
                       "separated": separated}
    columns = [stimulus.index(c) for c in kept]
    counts_kept = Counts(yes=counts.yes[..., columns], n=counts.n[..., columns],
                         conditions=tuple(kept))
    slopes = chosen == SLOPES and len(kept) > 1
    model = cells(counts_kept, slopes=slopes)
    n_agq = 1 if slopes else N_AGQ
    best = glmm.fit(model, n_agq)
    se = best.std_error[0]
    fixed = []
    for i, name in enumerate(model.fixed_names):
        estimate = float(best.beta[0, i])
        # a term whose log-odds walk off to infinity (a separated condition) has no finite
        # estimate: infinite, its Wald numbers meaningless
        unbounded = not np.isfinite(se[i])
        low, high = glmm.profile_interval(model, best, i, n_agq=n_agq, confidence=confidence)
        z = estimate / se[i] if np.isfinite(se[i]) and se[i] > 0 else np.nan
        fixed.append({
            "term": name,
            "estimate": float(np.sign(estimate) * np.inf) if unbounded else estimate,
            "std_error": None if unbounded else float(se[i]),
            "z_value": None if unbounded else float(z),
            "p_value": None if unbounded else float(2 * stats.norm.sf(abs(z))),
            "ci_low": float(low), "ci_high": float(high), "method": "profile likelihood",
            "wald_ci_low": None if unbounded else estimate - z_crit * float(se[i]),
            "wald_ci_high": None if unbounded else estimate + z_crit * float(se[i]),
        })
    family = pairs(stimulus)
    contrasts = []
    x = model.x
    for j, (a, b) in enumerate(family):
        unbounded = a in separated or b in separated
        estimate = error = np.nan
        if not unbounded:
            vector = x[kept.index(a)] - x[kept.index(b)]
            estimate, error = (float(v[0]) for v in glmm.wald(best, vector))
        contrasts.append({
            "condition_a": a, "condition_b": b,
            "log_odds_ratio": None if unbounded else estimate,
            "std_error": None if unbounded else error,
            "wald_ci_low": None if unbounded else estimate - z_crit * error,
            "wald_ci_high": None if unbounded else estimate + z_crit * error,
            "odds_ratio": None if unbounded else float(np.exp(estimate)),
            "odds_ratio_ci_low": None if unbounded else float(np.exp(estimate - z_crit * error)),
            "odds_ratio_ci_high": None if unbounded else float(np.exp(estimate + z_crit * error)),
            "wald_p": None if unbounded else float(2 * stats.norm.sf(abs(estimate / error))),
            "lrt_statistic": float(tests.pair_statistic[0, j]),
            "p_value": float(tests.pair_p[0, j]), "p_holm": float(tests.pair_p_holm[0, j]),
        })
    probabilities = []
    vcov = best.vcov[0]
    for i, c in enumerate(stimulus):
        if c in separated:
            eta, error = (np.inf if counts.yes[0, :, i].sum() else -np.inf), np.nan
        else:
            row = x[kept.index(c)]
            eta = float(row @ best.beta[0])
            error = float(np.sqrt(row @ vcov @ row))
        finite = c not in separated and np.isfinite(error)
        probabilities.append({
            "condition": c,
            "p_yes": float(1 / (1 + np.exp(-eta))),
            "ci_low": float(1 / (1 + np.exp(-(eta - z_crit * error)))) if finite else None,
            "ci_high": float(1 / (1 + np.exp(-(eta + z_crit * error)))) if finite else None,
            "observed": float(counts.yes[0, :, i].sum() / counts.n[0, :, i].sum()),
        })
    covariance = best.covariance[0]
    sd = np.sqrt(np.diag(covariance))
    random = [{"term": name, "variance": float(covariance[i, i]), "sd": float(sd[i])}
              for i, name in enumerate(model.random_names)]
    correlations = [
        {"term_a": model.random_names[i], "term_b": model.random_names[j],
         "correlation": float(covariance[i, j] / (sd[i] * sd[j])) if sd[i] * sd[j] > 0 else None}
        for i in range(len(sd)) for j in range(i + 1, len(sd))
    ]
    k = len(stimulus)
    singular = bool(best.singular[0])
    for c in separated:
        fixed.append({
            "term": f"{c} (separated)", "estimate": float(probabilities[stimulus.index(c)]
                                                          ["p_yes"] * 2 - 1) * np.inf,
            "std_error": None, "z_value": None, "p_value": None, "ci_low": None,
            "ci_high": None, "method": "separated: all trials the same answer",
            "wald_ci_low": None, "wald_ci_high": None,
        })
    return base | {
        "computed": True,
        "reason": "",
        "reference": kept[0],
        "formula": formula(kept, SLOPES if slopes else INTERCEPT_ONLY),
        "structure": SLOPES if slopes else INTERCEPT_ONLY,
        "family": "binomial (logit link)",
        "n_agq": int(n_agq),
        "approximation": (f"adaptive Gauss-Hermite quadrature, {n_agq} points" if n_agq > 1
                          else "Laplace"),
        "log_likelihood": float(best.log_likelihood[0]),
        "deviance": float(best.deviance[0]),
        "aic": float(best.deviance[0] + 2 * (best.beta.shape[1] + best.theta.shape[1])),
        "converged": bool(best.converged[0]),
        "iterations": int(best.iterations[0]),
        "singular": singular,
        "theta": [float(v) for v in best.theta[0]],
        "separated": separated,
        "fixed_effects": fixed,
        "random_effects": random,
        "correlations": correlations,
        "contrasts": contrasts,
        "probabilities": probabilities,
        "condition_lrt": None if k < 2 else {
            "statistic": float(tests.omnibus_statistic[0]), "df": k - 1,
            "p_value": float(tests.omnibus_p[0])},
        "selection": None if k < 2 else {
            "chosen": chosen,
            "alpha": SLOPE_ALPHA,
            "statistic": float(tests.slope_statistic[0]),
            "df": glmm.n_theta(k) - 1,
            "p_value": float(tests.slope_p[0]),
            "slopes_singular": bool(tests.slope_singular[0]),
            "intercept_singular": bool(tests.intercept_singular[0]),
            "slopes_formula": formula(stimulus, SLOPES),
            "intercept_formula": formula(stimulus, INTERCEPT_ONLY),
        },
    }


def glmm_table(result: dict) -> pd.DataFrame:
    """``glmm.csv``: one row per fixed effect (:data:`GLMM_COLUMNS`)."""
    return pd.DataFrame(result.get("fixed_effects") or [], columns=list(GLMM_COLUMNS))
