"""The GLMM's library choice, measured (issue 24, item 2): agreement with lme4's glmer (the
oracle) and time per fit, on the paper's session and three generated data sets, for

* ``analysis.glmm`` (this project: Laplace / adaptive Gauss-Hermite on numpy),
* ``mixedlm`` (PyPI, a Rust backend that claims lme4's results; optional, not a dependency),
* statsmodels' ``BinomialBayesMixedGLM`` (a variational / MAP approximation; its
  "estimates" are posterior means or modes, and it has no log-likelihood to compare).

lme4 runs through Rscript (analysis.lme4_oracle; Debian's r-base-core and r-cran-lme4), its
time is glmer's own (R's elapsed time, without starting R). Prints one table per model and
the ratio of the times against lme4's in the same run. Skips what is not installed.

Then the population psychometric function (analysis.population) on the recorded
ub_threshold and ub_staircase sessions: the time of the whole fit (random structure, three
profile-likelihood intervals), wall and CPU, with the number of GLMM fits it took.

    python benchmarks/glmm.py
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "analysis"))
sys.path.insert(0, str(ROOT / "tests"))

from test_glmm import DATASETS, MODELS, ours, relative  # noqa: E402

from analysis import lme4_oracle  # noqa: E402

REPEATS = 5


def timed(fn, repeats: int = REPEATS):
    fn()  # warm
    started = time.perf_counter()
    for _ in range(repeats):
        out = fn()
    return out, (time.perf_counter() - started) / repeats


def with_mixedlm(trials, formula: str, n_agq: int):
    import mixedlm

    frame = trials.assign(condition=trials["condition"].astype("category"))
    return mixedlm.glmer(formula, frame, family=mixedlm.families.Binomial(), nAGQ=n_agq)


def with_statsmodels(trials):
    from statsmodels.genmod.bayes_mixed_glm import BinomialBayesMixedGLM

    model = BinomialBayesMixedGLM.from_formula(
        "yes ~ C(condition)", {"participant": "0 + C(participant)"}, trials)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return model.fit_map()


def population_times() -> None:
    import pandas as pd

    from analysis import glmm, population

    fits = {"n": 0}
    original = glmm.fit

    def counted(*args, **kwargs):
        fits["n"] += 1
        return original(*args, **kwargs)

    population.glmm.fit = counted
    try:
        print(f"{'population fit':<34} {'structure':<10} {'threshold (95 % CI)':<30} "
              f"{'fits':>5} {'wall s':>7} {'CPU s':>7}")
        for name in ("ub_threshold_seed7", "ub_staircase_seed3"):
            trials = pd.read_csv(ROOT / "tests" / "analysis" / "data" / f"{name}_trials.csv",
                                 keep_default_na=False)
            level = pd.to_numeric(trials["stimulus_level"], errors="coerce")
            catch = trials["is_catch"].astype(str) == "True"
            fits["n"] = 0
            wall, cpu = time.perf_counter(), time.process_time()
            entry = population.population_fit(trials["participant"], level,
                                              trials["response"] == "yes", catch,
                                              sigmoid="normal", scale="log")
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            ci = (f"{entry['threshold']:.4g} [{entry['threshold_ci_low']:.4g}, "
                  f"{entry['threshold_ci_high']:.4g}] m/s")
            print(f"{name:<34} {entry['structure']:<10} {ci:<30} {fits['n']:>5} "
                  f"{wall:>7.1f} {cpu:>7.1f}")
    finally:
        population.glmm.fit = original


def main() -> int:
    population_times()
    if not lme4_oracle.has_lme4():
        print("glmm: Rscript with lme4 not found (apt-get install r-base-core r-cran-lme4); "
              "nothing to compare with")
        return 0
    try:
        import mixedlm  # noqa: F401

        have_mixedlm = True
    except ImportError:
        have_mixedlm = False
        print("glmm: mixedlm is not installed (pip install mixedlm): left out")
    header = (f"{'model':<20} {'data set':<18} {'library':<22} {'max rel beta':>13} "
              f"{'max rel SE':>11} {'rel logLik':>11} {'ms/fit':>9} {'vs lme4':>8}")
    print(header)
    for model, (formula, slopes, n_agq) in MODELS.items():
        for name, make in DATASETS.items():
            trials = make()
            ref = lme4_oracle.glmer(trials, formula, n_agq=n_agq, levels=["C1", "C2"])
            beta_ref = list(ref.fixef.values())
            se_ref = list(ref.se_exact.values())
            default = lme4_oracle.glmer(trials, formula, n_agq=n_agq, levels=["C1", "C2"],
                                        tight=False)
            lme4_ms = 1e3 * ref.seconds
            fit, seconds = timed(lambda t=trials, s=slopes, k=n_agq: ours(t, s, k))
            results = [
                ("lme4 glmer (default)", list(default.fixef.values()), list(default.se.values()),
                 default.loglik, 1e3 * default.seconds),
                ("analysis.glmm", fit.beta[0], fit.std_error[0], fit.log_likelihood[0],
                 1e3 * seconds),
            ]
            if have_mixedlm:
                try:
                    m, s = timed(lambda t=trials, f=formula, k=n_agq: with_mixedlm(t, f, k), 2)
                    results.append(("mixedlm", list(m.fixef().values()),
                                    np.sqrt(np.diag(np.asarray(m.vcov()))),
                                    float(m.logLik().value), 1e3 * s))
                except Exception as exc:  # noqa: BLE001 - a third party's failure is a result
                    print(f"  mixedlm failed on {name}, {model}: {type(exc).__name__}: {exc}")
            if not slopes and n_agq == 1:
                b, s = timed(lambda t=trials: with_statsmodels(t), 2)
                results.append(("statsmodels BayesMixed", b.fe_mean, b.fe_sd, np.nan, 1e3 * s))
            for library, beta, se, loglik, ms in results:
                ll = relative(loglik, ref.loglik) if np.isfinite(loglik) else np.nan
                print(f"{model:<20} {name:<18} {library:<22} {relative(beta, beta_ref):>13.2e} "
                      f"{relative(se, se_ref):>11.2e} {ll:>11.2e} {ms:>9.1f} "
                      f"{ms / lme4_ms:>7.2f}x")
            print(f"{model:<20} {name:<18} {'lme4 glmer (tight)':<22} {'oracle':>13} "
                  f"{'':>11} {'':>11} {lme4_ms:>9.1f} {1.0:>7.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
