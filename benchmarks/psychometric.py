"""Cost of one psychometric fit, by part, against the point estimate alone (same process).

    .venv/bin/python benchmarks/psychometric.py

Parts: the maximum-likelihood point estimate (the baseline), the identification check (the
profile likelihood of a and ln b at the ends of their search range, analysis/psychometric.py),
the whole profiles that only a not-identified fit computes, and the whole ``fit_psychometric``
with 1000 bootstrap refits. Two data sets on the ub_threshold protocol's levels (guess and
lapse fitted): a smooth participant (40 trials per level) and a step-like one (10 per level).
A step-like fit skips the bootstrap and computes profile-likelihood intervals instead.
Prints median times over repeats and their ratio to the baseline; asserts nothing.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy import special

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from analysis import psychometric  # noqa: E402

LEVELS = np.array([0.05, 0.1, 0.15, 0.2, 0.3, 0.4])
REPEATS = 7


def _median_s(function) -> float:
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _case(name: str, y: np.ndarray, n: np.ndarray) -> None:
    t = np.log(LEVELS)
    span = t.max() - t.min()
    lo = np.array([t.min() - span, np.log(span * 1e-3), 0.0, 0.0])
    hi = np.array([t.max() + span, np.log(span * 10), 0.5, 0.1])
    free = lo < hi
    theta = psychometric._maximum_likelihood("normal", t, y, n, lo, hi, free)

    def check() -> None:
        for i in (0, 1):
            psychometric._profile("normal", t, y, n, lo, hi, theta, i, np.array([lo[i], hi[i]]))

    def profiles() -> None:
        for i in (0, 1):
            psychometric._profile("normal", t, y, n, lo, hi, theta, i)

    def whole() -> psychometric.PsychometricFit:
        return psychometric.fit_psychometric(LEVELS, y, n, scale="log", bootstrap=1000, seed=0)

    baseline = _median_s(lambda: psychometric._maximum_likelihood("normal", t, y, n, lo, hi, free))
    fit = whole()
    print(f"{name}: not identified {list(fit.not_identified)}, {fit.interval_method}")
    for part, seconds in (
        ("point estimate (baseline)", baseline),
        ("identification check", _median_s(check)),
        ("whole profiles (if needed)", _median_s(profiles)),
        ("whole fit, bootstrap 1000", _median_s(whole)),
    ):
        print(f"  {part:<30} {1000 * seconds:7.1f} ms  ratio {seconds / baseline:5.2f}")


def main() -> None:
    rng = np.random.default_rng(0)
    smooth = rng.binomial(40, 0.05 + 0.93 * special.ndtr((np.log(LEVELS) - np.log(0.15)) / 0.6))
    _case("smooth, 40 trials per level", smooth.astype(float), np.full(LEVELS.size, 40.0))
    step = np.array([0, 1, 10, 10, 10, 10], dtype=float)
    _case("step-like, 10 trials per level", step, np.full(LEVELS.size, 10.0))


if __name__ == "__main__":
    main()
