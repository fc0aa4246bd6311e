"""The population psychometric function (analysis.population) and the psychometric response
of analysis.glmm it is fitted with: against closed forms (the logit it reduces to, the
integral by scipy's quadrature, the one-observer likelihood of analysis.psychometric at a
zero variance), invariants (the profile interval's ends, a change of units), lme4's glmer
on a data set where ``yes ~ x + (1 + x | participant)`` applies, and the report on the
shipped ub_threshold and ub_staircase sessions (their trials, as recorded, in data/)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import integrate, stats
from scipy.special import expit

from analysis import glmm, population
from analysis.psychometric import fit_psychometric
from analysis.report import report

DATA = Path(__file__).parent / "data"
REL = 1e-4  # agreement with lme4 asked by issue 24


def generated(seed: int, participants: int = 12, *, guess: float = 0.0, lapse: float = 0.0,
              sd=(0.6, 0.5), sigmoid=expit, catch: int = 0) -> pd.DataFrame:
    """Trials at six levels (constant stimuli, log axis): P(yes) = g + (1 - g - l)
    F(b0 + u0 + (b1 + u1) ln(x / 0.1)), independent random intercept and slope."""
    rng = np.random.default_rng(seed)
    levels = np.array([0.03, 0.05, 0.08, 0.12, 0.2, 0.35])
    rows = []
    for i in range(participants):
        u0, u1 = rng.normal(0, sd[0]), rng.normal(0, sd[1])
        for level in levels:
            p = guess + (1 - guess - lapse) * sigmoid(0.3 + u0 + (2.5 + u1) * np.log(level / 0.1))
            rows += [(f"P{i + 1:02d}", level, int(rng.random() < p), False) for _ in range(12)]
        rows += [(f"P{i + 1:02d}", np.nan, int(rng.random() < guess), True)
                 for _ in range(catch)]
    return pd.DataFrame(rows, columns=["participant", "level", "yes", "catch"])


def design_of(frame: pd.DataFrame) -> population.Design:
    return population.Design.from_levels(frame["participant"], frame["level"], frame["yes"],
                                         frame["catch"], scale="log")


def natural_start(model: population.Model, theta: list[float]):
    b0, b1, g, lam = population.start_values(model)
    beta = np.concatenate([[b0, b1], model.rate_parameters(g, lam)])
    return np.array([theta]), beta[None]


# ------------------------------------------------------------ the psychometric response


def test_without_guess_and_lamthe_response_is_the_logit_of_glmm() -> None:
    """A logistic F with g = l = 0 through glmm.Psychometric gives the deviance of the
    linear logit cells, Laplace and quadrature, at any parameters."""
    d = design_of(generated(1))
    model = population.Model(design=d, sigmoid="logistic", slopes=True, guess=0.0, lapse=0.0)
    cells = model.natural()
    t_c = np.where(d.stimulus, d.t - d.center, 0.0)
    linear = glmm.Cells(y=d.yes[None], n=d.n[None], x=np.stack([np.ones_like(t_c), t_c], -1)[None],
                        z=np.stack([np.ones_like(t_c), t_c], -1)[None],
                        fixed_names=("b0", "b1"), random_names=("1", "t"))
    theta, beta = np.array([[0.7, 0.2, 0.4]]), np.array([[0.3, 2.2]])
    for n_agq in (1,):
        assert glmm.deviance(cells, theta, beta, n_agq)[0] == pytest.approx(
            glmm.deviance(linear, theta, beta, n_agq)[0], rel=1e-12)
    single = population.Model(design=d, sigmoid="logistic", guess=0.0, lapse=0.0).natural()
    one = linear.replace(z=linear.z[..., :1])
    assert glmm.deviance(single, theta[:, :1], beta, 15)[0] == pytest.approx(
        glmm.deviance(one, theta[:, :1], beta, 15)[0], rel=1e-12)


@pytest.mark.parametrize("sigmoid", ["normal", "logistic", "gumbel"])
def test_the_deviance_is_the_integral_by_scipys_quadrature(sigmoid) -> None:
    """With guess, lapse and catch trials: -2 log of each participant's integral over its
    random intercept (scipy.integrate.quad, the trials' Bernoulli likelihood written out)
    is the 25-point quadrature's deviance; the Laplace approximation is not."""
    frame = generated(2, participants=4, guess=0.05, lapse=0.03, catch=10)
    d = design_of(frame)
    model = population.Model(design=d, sigmoid=sigmoid)
    theta, beta = np.array([[0.9]]), np.array([[0.4, 2.0, *model.rate_parameters(0.06, 0.04)]])
    g, lam = model.rates(beta[0, 2:][None])
    cdf = {"normal": stats.norm.cdf, "logistic": expit,
           "gumbel": lambda z: -np.expm1(-np.exp(z))}[sigmoid]
    exact = 0.0
    for p in d.participants:
        own = frame[frame["participant"] == p]
        t = np.log(own["level"].to_numpy()) - d.center
        catch, yes = own["catch"].to_numpy(), own["yes"].to_numpy()

        def log_integrand(u, t=t, catch=catch, yes=yes):
            psi = g[0] + (1 - g[0] - lam[0]) * np.where(
                catch, 0.0, cdf(beta[0, 0] + theta[0, 0] * u + beta[0, 1] * t))
            return np.sum(np.where(yes == 1, np.log(psi), np.log1p(-psi))) - u * u / 2

        # the integrand's scale taken out (it is ~e^-180: below quad's absolute tolerance)
        top = max(log_integrand(u) for u in np.linspace(-6, 6, 121))
        value, _ = integrate.quad(lambda u, f=log_integrand, top=top: np.exp(f(u) - top), -12,
                                  12, epsabs=0, epsrel=1e-13, limit=200)
        exact += -2 * (np.log(value / np.sqrt(2 * np.pi)) + top)
    cells = model.natural()
    assert glmm.deviance(cells, theta, beta, 25)[0][0] == pytest.approx(exact, rel=1e-9)
    assert abs(glmm.deviance(cells, theta, beta, 1)[0][0] - exact) > 1e-5


def test_at_zero_variance_the_likelihood_is_the_one_observer_fit() -> None:
    """theta = 0: the deviance is -2 log L of analysis.psychometric's fit of the pooled
    trials at its own estimates (its threshold, scale, guess and lapse conventions)."""
    frame = generated(3, participants=5, guess=0.04, lapse=0.02)
    d = design_of(frame)
    one = fit_psychometric(frame["level"], frame["yes"], 1, sigmoid="normal", scale="log",
                           bootstrap=0)
    model = population.Model(design=d, sigmoid="normal")
    b1 = 1 / one.scale
    b0 = (d.center - one.location) / one.scale
    beta = np.concatenate([[b0, b1], model.rate_parameters(one.guess, one.lapse)])[None]
    g, lam = model.rates(beta[0, 2:][None])
    assert (g[0], lam[0]) == pytest.approx((one.guess, one.lapse), rel=1e-12, abs=1e-12)
    deviance, _ = glmm.deviance(model.natural(), np.zeros((1, 1)), beta, 1)
    assert deviance[0] == pytest.approx(-2 * one.log_likelihood, rel=1e-9)


# ------------------------------------------------------------------------ the estimates


@pytest.fixture(scope="module")
def simulated() -> dict:
    """The population fit of generated data with guess, lapse and catch trials."""
    frame = generated(4, guess=0.05, lapse=0.03, catch=10, sd=(0.6, 0.0))
    return {"frame": frame, "fit": population.population_fit(
        frame["participant"], frame["level"], frame["yes"], frame["catch"],
        sigmoid="logistic", scale="log")}


def test_the_interval_ends_are_where_the_profile_deviance_rises_by_the_quantile(simulated):
    frame = simulated["frame"]
    d = design_of(frame)
    entry = simulated["fit"]
    assert entry["structure"] == population.INTERCEPT_ONLY and entry["converged"]
    model = population.Model(design=d, sigmoid="logistic")
    best = population.fit_model(model, natural_start(model, [1.0]))
    assert -best.deviance / 2 == pytest.approx(entry["log_likelihood"], rel=1e-9)
    target = stats.chi2.ppf(0.95, 1)
    for summary in population.summaries(model, {"line": best.line, "rates": best.rates})[:3]:
        low, high = entry[f"{summary.name}_ci_low"], entry[f"{summary.name}_ci_high"]
        assert low < entry[summary.name] < high
        for end in (low, high):
            w = float(np.log(end))  # the working axes: ln of the threshold, slope, width
            cells = model.cells(lambda v, r, w=w, s=summary: s.solve(w, v, r), summary.n_free)
            start = np.concatenate([summary.free(*best.line), best.fit.beta[0, 2:]])[None]
            refit = glmm.fit(cells, model.n_agq, start=model.start(best.fit.theta[:1], start,
                                                                  summary.n_free))
            assert refit.deviance[0] - best.deviance == pytest.approx(target, rel=1e-4)


def test_a_change_of_units_scales_the_threshold_slope_and_width(simulated):
    frame = simulated["frame"].assign(level=simulated["frame"]["level"] * 1000.0)  # mm/s
    scaled = population.population_fit(frame["participant"], frame["level"], frame["yes"],
                                       frame["catch"], sigmoid="logistic", scale="log")
    entry = simulated["fit"]
    for name, factor in (("threshold", 1e3), ("width", 1e3), ("slope", 1e-3)):
        for key in (name, f"{name}_ci_low", f"{name}_ci_high"):
            assert scaled[key] == pytest.approx(entry[key] * factor, rel=1e-6)
    assert scaled["guess"] == pytest.approx(entry["guess"], rel=1e-6)


def test_the_generating_values_are_recovered(simulated):
    entry = simulated["fit"]
    threshold = 0.1 * np.exp(-0.3 / 2.5)  # where F = 0.5 for u = 0
    assert entry["threshold_ci_low"] < threshold < entry["threshold_ci_high"]
    assert abs(entry["guess"] - 0.05) < 0.03 and entry["lapse"] <= 0.1


# ------------------------------------------------------------------------------ lme4


@pytest.fixture(scope="module")
def logistic_data() -> pd.DataFrame:
    """No guess or lapse, a random intercept and slope: glmer's model."""
    return generated(11, participants=14, sd=(0.7, 0.6))


@pytest.mark.parametrize("slopes", [True, False], ids=["slopes, Laplace", "intercept, AGQ"])
def test_estimates_standard_errors_and_log_likelihood_equal_lme4s(rscript, logistic_data,
                                                                  slopes):
    from analysis import lme4_oracle

    frame = logistic_data.assign(x=np.log(logistic_data["level"]))
    formula = "yes ~ x + (1 + x | participant)" if slopes else "yes ~ x + (1 | participant)"
    n_agq = 1 if slopes else 15
    theirs = lme4_oracle.glmer(frame[["participant", "yes", "x"]], formula, n_agq=n_agq)
    d = design_of(logistic_data)
    model = population.Model(design=d, sigmoid="logistic", slopes=slopes, guess=0.0,
                             lapse=0.0, agq=n_agq)
    mine = population.fit_model(model, natural_start(model, [1.0, 0.0, 1.0] if slopes else [1.0]))
    assert mine.fit.converged[0] and not theirs.singular and not mine.fit.singular[0]
    # ours is centred at c: b0 at x = 0 is b0 - b1 c, its variance from the covariance
    b0, b1 = mine.line
    c = d.center
    vcov = mine.fit.vcov[0]
    se_b0 = np.sqrt(vcov[0, 0] - 2 * c * vcov[0, 1] + c * c * vcov[1, 1])
    assert abs(b0 - b1 * c - theirs.fixef["(Intercept)"]) / abs(theirs.fixef["(Intercept)"]) < REL
    assert abs(b1 - theirs.fixef["x"]) / abs(theirs.fixef["x"]) < REL
    assert abs(se_b0 - theirs.se_exact["(Intercept)"]) / theirs.se_exact["(Intercept)"] < REL
    assert abs(np.sqrt(vcov[1, 1]) - theirs.se_exact["x"]) / theirs.se_exact["x"] < REL
    assert abs(-mine.deviance / 2 - theirs.loglik) / abs(theirs.loglik) < REL
    # the population threshold, where the logit is 0
    theirs_threshold = np.exp(-theirs.fixef["(Intercept)"] / theirs.fixef["x"])
    summary = population.summaries(model, {"line": mine.line, "rates": mine.rates})[0]
    mine_threshold = summary.to_report(summary.value(*mine.line, *mine.rates))
    assert abs(mine_threshold - theirs_threshold) / theirs_threshold < REL


# ------------------------------------------------------------------ shipped protocols


@pytest.fixture(scope="module", params=["ub_threshold_seed7", "ub_staircase_seed3"])
def shipped(request, tmp_path_factory) -> tuple[str, dict]:
    """The report of a session of protocols/ub_threshold.yaml (seed 7) or
    ub_staircase.yaml (seed 3), its trials as recorded (practice left out)."""
    directory = tmp_path_factory.mktemp(request.param)
    (directory / "trials.csv").write_bytes((DATA / f"{request.param}_trials.csv").read_bytes())
    result = report([directory], bootstrap=50, formats=("md",))
    return request.param, result


def test_the_shipped_sessions_get_a_population_function_beside_the_participants(shipped):
    name, result = shipped
    stats_json = json.loads((result.out_dir / "stats.json").read_text(encoding="utf-8"))
    fits = stats_json["population_psychometric"]["fits"]
    assert [(f["condition"], f["stimulus_parameter"], f["unit"]) for f in fits] == [
        ("C1", "u_b_m_s", "m/s")]
    entry = fits[0]
    assert entry["converged"] and entry["interval_method"] == "profile likelihood"
    for key in ("threshold", "slope", "width"):
        assert 0 < entry[f"{key}_ci_low"] < entry[key] < entry[f"{key}_ci_high"] < np.inf
    assert entry["n_participants"] == 10 and entry["n_catch_trials"] > 0
    per_participant = [f["threshold"] for f in stats_json["psychometric"]["fits"]
                       if f["participant"] != "pooled"]
    assert min(per_participant) < entry["threshold"] < max(per_participant)
    assert 0.05 < entry["threshold"] < 0.12  # U_B of the click, m/s
    table = pd.read_csv(result.out_dir / "population_psychometric.csv")
    assert table["threshold"].tolist() == pytest.approx([entry["threshold"]], rel=1e-12)
    text = (result.out_dir / "report.md").read_text(encoding="utf-8")
    assert "Population psychometric function" in text and "Threshold (m/s)" in text


def test_the_population_fit_is_deterministic(shipped):
    """No random number is drawn: the same trials give the same numbers, bit for bit."""
    from analysis.io import load_sessions

    _, result = shipped
    dataset = load_sessions([result.out_dir.parent])
    again = population.analyse_population(dataset.trials, dataset.conditions, sigmoid="normal")
    assert again["fits"][0] == result.stats["population_psychometric"]["fits"][0]
