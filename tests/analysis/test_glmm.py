"""The GLMM (analysis.glmm, analysis.mixed_model) against closed forms and invariants, and
against lme4's glmer itself (Debian's r-base-core and r-cran-lme4, installed by the test
setup when missing): the fixed effects, their standard errors and the log-likelihood
within 1e-4 relative, on the paper's session and three generated data sets (few
participants, a near-ceiling condition, a singular fit), at the same approximation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
from scipy import integrate
from scipy.special import expit

from analysis import glmm, mixed_model
from analysis.stats import holm

DATA = Path(__file__).parent / "data"
#: relative agreement with lme4 asked by issue 24
REL = 1e-4


def paper_trials() -> pd.DataFrame:
    """The stimulus trials of the paper's session (protocols/paper.yaml, seed 2020, the
    model participants): participant, condition, yes (0/1); C0 (catch) left out as the
    report's GLMM leaves it."""
    trials = pd.read_csv(DATA / "paper_seed2020_trials.csv")
    return trials[trials["condition"] != "C0"].reset_index(drop=True)


def generated(seed: int, participants: int, intercepts: tuple[float, float],
              sd: float, repetitions: int = 10) -> pd.DataFrame:
    """Trials of C1 and C2 with a random intercept of standard deviation ``sd``."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(participants):
        b = rng.normal(0, sd)
        for condition, eta in zip(("C1", "C2"), intercepts, strict=True):
            p = expit(eta + b)
            rows += [(f"P{i + 1:02d}", condition, int(rng.random() < p))
                     for _ in range(repetitions)]
    return pd.DataFrame(rows, columns=["participant", "condition", "yes"])


DATASETS = {
    "paper": paper_trials,
    # 3 participants
    "few participants": lambda: generated(1, 3, (1.5, -0.5), 0.8),
    # C1 at 98 %, 8 of 10 participants at 100 % (lme4 converges: no complete separation)
    "near ceiling": lambda: generated(1, 10, (4.0, -0.3), 0.8),
    # no participant variation: the random intercept's variance is estimated at 0
    "singular": lambda: generated(1, 8, (0.8, -0.6), 0.0),
}
MODELS = {
    "intercept, AGQ": ("yes ~ condition + (1 | participant)", False, mixed_model.N_AGQ),
    "intercept, Laplace": ("yes ~ condition + (1 | participant)", False, 1),
    "slopes, Laplace": ("yes ~ condition + (1 + condition | participant)", True, 1),
}


def counts_of(trials: pd.DataFrame) -> mixed_model.Counts:
    frame = trials.rename(columns={"yes": "response_yes"})
    participants = sorted(frame["participant"].unique())
    return mixed_model.Counts.from_trials(frame, ["C1", "C2"], participants)


def ours(trials: pd.DataFrame, slopes: bool, n_agq: int) -> glmm.Fit:
    return glmm.fit(mixed_model.cells(counts_of(trials), slopes=slopes), n_agq)


def relative(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.abs(b)))


# ---------------------------------------------------------------- without R


def test_laplace_is_one_point_quadrature_and_quadrature_converges_to_the_integral() -> None:
    """-2 log of each participant's integral by scipy's quad equals the deviance of
    adaptive quadrature with enough points; one point is the Laplace approximation."""
    counts = counts_of(DATASETS["few participants"]())
    model = mixed_model.cells(counts, slopes=False)
    theta, beta = np.array([[1.3]]), np.array([[1.1, -1.4]])
    exact = 0.0
    for i in range(counts.yes.shape[1]):
        y, n = counts.yes[0, i], counts.n[0, i]

        def integrand(u, y=y, n=n):
            eta = beta[0] @ model.x.T + theta[0, 0] * u
            return np.exp(np.sum(y * eta - n * np.logaddexp(0, eta)) - u * u / 2) / np.sqrt(
                2 * np.pi)

        exact += -2 * np.log(integrate.quad(integrand, -12, 12, epsabs=1e-14)[0])
    d25, _ = glmm.deviance(model, theta, beta, 25)
    assert d25[0] == pytest.approx(exact, rel=1e-10)
    d1, _ = glmm.deviance(model, theta, beta, 1)
    assert glmm.deviance(model, theta, beta, 1)[0] == pytest.approx(d1)
    assert abs(d1[0] - exact) > 1e-4  # Laplace is an approximation


def test_a_batch_gives_each_data_set_its_own_fit_bit_for_bit() -> None:
    sets = [counts_of(DATASETS[k]()) for k in ("few participants", "singular")]
    p = max(c.yes.shape[1] for c in sets)

    def pad(a):
        return np.pad(a, ((0, 0), (0, p - a.shape[1]), (0, 0)))

    batch = mixed_model.Counts(yes=np.concatenate([pad(c.yes) for c in sets]),
                               n=np.concatenate([pad(c.n) for c in sets]),
                               conditions=("C1", "C2"))
    for slopes in (False, True):
        together = glmm.fit(mixed_model.cells(batch, slopes=slopes), 1)
        for b, c in enumerate(sets):
            alone = glmm.fit(mixed_model.cells(c, slopes=slopes), 1)
            assert np.array_equal(alone.beta[0], together.beta[b])
            assert alone.deviance[0] == together.deviance[b]


def test_a_singular_fit_is_the_logistic_regression() -> None:
    """With the variance at 0 the model is the GLM: statsmodels' Logit."""
    trials = DATASETS["singular"]()
    fit = ours(trials, False, 1)
    assert fit.singular[0] and abs(fit.theta[0, 0]) < 1e-4
    x = np.column_stack([np.ones(len(trials)), (trials["condition"] == "C2").to_numpy(float)])
    logit = sm.Logit(trials["yes"].to_numpy(float), x).fit(disp=0)
    assert fit.beta[0] == pytest.approx(logit.params, rel=1e-6)
    assert fit.log_likelihood[0] == pytest.approx(logit.llf, rel=1e-9)
    assert fit.std_error[0] == pytest.approx(logit.bse, rel=1e-4)


def test_a_separated_condition_gives_finite_likelihood_ratio_tests() -> None:
    """C1 all 'yes': its log-odds are infinite, the test of C1 vs C2 is not."""
    counts = counts_of(DATASETS["few participants"]())
    yes = counts.yes.copy()
    yes[..., 0] = counts.n[..., 0]
    tests = mixed_model.condition_tests(
        mixed_model.Counts(yes=yes, n=counts.n, conditions=counts.conditions))
    assert tests.separated[0].tolist() == [True, False]
    assert np.isfinite(tests.pair_statistic[0, 0]) and tests.pair_statistic[0, 0] > 0
    assert 0 < tests.pair_p[0, 0] < 1


def test_holm_rows_is_the_reports_holm() -> None:
    p = np.random.default_rng(3).random((40, 3))
    p[5, 1] = np.nan
    got = mixed_model.holm_rows(p)
    for row, want in zip(got, p, strict=True):
        assert np.array_equal(row, holm(want), equal_nan=True)


def test_the_random_slopes_are_kept_only_where_supported() -> None:
    paper = mixed_model.condition_tests(counts_of(paper_trials()))
    assert paper.structure[0] == mixed_model.SLOPES and paper.slope_p[0] < 0.2
    singular = mixed_model.condition_tests(counts_of(DATASETS["singular"]()))
    assert singular.structure[0] == mixed_model.INTERCEPT_ONLY


# ---------------------------------------------------------------- against lme4


@pytest.fixture(scope="module")
def lme4(rscript):
    from analysis import lme4_oracle

    cache = {}

    def fit(dataset: str, model: str):
        if (dataset, model) not in cache:
            formula, _, n_agq = MODELS[model]
            cache[dataset, model] = lme4_oracle.glmer(DATASETS[dataset](), formula,
                                                      n_agq=n_agq, levels=["C1", "C2"])
        return cache[dataset, model]

    return fit


@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize("dataset", list(DATASETS))
def test_estimates_standard_errors_and_log_likelihood_equal_lme4s(lme4, dataset, model):
    _, slopes, n_agq = MODELS[model]
    theirs = lme4(dataset, model)
    mine = ours(DATASETS[dataset](), slopes, n_agq)
    assert mine.converged[0]
    if slopes and theirs.singular:
        # glmer's bounded optimiser stops on theta_11 = 0; Lambda's columns may change sign,
        # so the unconstrained optimum is in the same model and can only be as high or
        # higher (few participants: -37.929 vs -38.001). Both are singular, and the report
        # drops the slopes of a singular fit either way.
        assert mine.singular[0]
        assert mine.log_likelihood[0] >= theirs.loglik - REL * abs(theirs.loglik)
        return
    assert relative(mine.beta[0], list(theirs.fixef.values())) < REL
    assert relative(mine.log_likelihood[0], theirs.loglik) < REL
    # lme4's deviance function differentiated by Richardson extrapolation: vcov()'s own
    # one-step Hessian is off by up to 1e-4 where theta and beta correlate
    assert relative(mine.std_error[0], list(theirs.se_exact.values())) < REL
    assert bool(mine.singular[0]) == theirs.singular


def test_the_papers_report_table_is_lme4s(lme4):
    """glmm.csv's estimates and standard errors for the paper are glmer's."""
    frame = pd.read_csv(DATA / "paper_seed2020_trials.csv").rename(
        columns={"yes": "response_yes"})
    frame["is_catch"] = frame["condition"] == "C0"
    result = mixed_model.analyse_conditions(frame, ["C0", "C1", "C2"], ["C0"],
                                            sorted(frame["participant"].unique()))
    model = "slopes, Laplace" if result["structure"] == mixed_model.SLOPES else "intercept, AGQ"
    assert result["formula"] == MODELS[model][0]
    theirs = lme4("paper", model)
    table = mixed_model.glmm_table(result)
    assert list(table["term"]) == list(theirs.fixef)
    assert relative(table["estimate"], list(theirs.fixef.values())) < REL
    assert relative(table["std_error"], list(theirs.se_exact.values())) < REL
    assert relative(result["log_likelihood"], theirs.loglik) < REL
