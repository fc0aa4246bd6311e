"""The report's pairwise tests on simulated replications (the fixed designs of a power
analysis), from :mod:`analysis` itself: the GLMM's likelihood-ratio test of each pair of
stimulus conditions (:func:`analysis.mixed_model.condition_tests`, the report's primary
test, random structure chosen as the report chooses it), the Wilcoxon signed-rank test on
the participants' success rates and the per-presentation exact McNemar test, each Holm over
the pairs of stimulus conditions the report compares; and the Clopper-Pearson interval of a
power."""

from __future__ import annotations

import gc
import itertools
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pandas as pd

from psychoclick.experiment.study import Study
from psychoclick.simulate.calibration import answers, build_bank

#: the confidence of the Clopper-Pearson interval of a power, and of a threshold's t interval
CONFIDENCE = 0.95


def clopper_pearson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The exact (Clopper-Pearson 1934) interval of a binomial proportion k / n: it never
    undercovers, which matters at the 0 % and 100 % a power often sits at."""
    from scipy.stats import beta

    tail = (1 - confidence) / 2
    low = 0.0 if k == 0 else float(beta.ppf(tail, k, n - k + 1))
    high = 1.0 if k == n else float(beta.ppf(1 - tail, k + 1, n - k))
    return low, high


# --- fixed designs: the report's tests on every replication -----------------------------


@dataclass(frozen=True, kw_only=True)
class PairTests:
    """The report's pairwise tests on replications ``start`` .. ``start + R - 1`` of one
    grid point, at every N, for the compared pairs: arrays (R, len(N), pairs)."""

    glmm_p: np.ndarray  # the GLMM's likelihood-ratio test (primary)
    glmm_p_holm: np.ndarray
    glmm_slopes: np.ndarray  # (R, len(N)): the random condition effects were kept
    wilcoxon_p: np.ndarray
    wilcoxon_p_holm: np.ndarray
    mcnemar_p: np.ndarray  # NaN when the design is not balanced
    mcnemar_p_holm: np.ndarray
    rank_biserial: np.ndarray
    mean_difference_pct: np.ndarray


def report_pairs(study: Study) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """(every pair the report tests, in its order; the pairs compared here): both are the
    pairs of stimulus (non-catch) conditions, since the report compares no success of a catch
    trial (a correct rejection) with a stimulus trial's (a hit)."""
    names = list(study.conditions)
    catch = {c for c in names if study.conditions[c].condition.catch}
    stimulus = [c for c in names if c not in catch]
    family = list(itertools.combinations(stimulus, 2))
    return family, list(family)


def is_balanced(study: Study) -> bool:
    """What the report decides (:func:`analysis.inference.is_balanced`) for a session of
    this design: every participant presented every condition equally often. Every
    simulated participant runs the same design, so one participant's counts decide."""
    from analysis.inference import is_balanced as report_is_balanced
    from psychoclick.experiment.design import plan

    counts: dict[str, int] = {}
    for pt in plan(study.design, np.random.default_rng(0)):
        if not pt.is_practice:
            counts[pt.condition] = counts.get(pt.condition, 0) + 1
    names = list(study.conditions)
    rates = pd.DataFrame({"participant": "P", "condition": names,
                          "trials": [counts.get(c, np.nan) for c in names]})
    return report_is_balanced(rates, ["P"], names)


@lru_cache(maxsize=1 << 16)
def _signed_rank_p(differences: tuple[float, ...]) -> float:
    """The report's Wilcoxon p of paired rates whose differences are ``differences``
    (sorted: the test depends only on their multiset; a - b is passed as (a - b) - 0,
    bit for bit the same differences)."""
    from analysis.stats import signed_rank_test

    d = np.array(differences)
    return signed_rank_test(d, np.zeros_like(d)).p_value


@lru_cache(maxsize=1 << 16)
def _mcnemar_p(a_only: int, b_only: int) -> float:
    """The report's exact McNemar p (statsmodels, ``exact=True``): a binomial test of the
    discordant blocks, which alone it depends on."""
    from statsmodels.stats.contingency_tables import mcnemar

    return float(mcnemar(np.array([[0, a_only], [b_only, 0]]), exact=True).pvalue)


@lru_cache(maxsize=1 << 16)
def _holm(p_values: tuple[float, ...]) -> tuple[float, ...]:
    from analysis.stats import holm

    return tuple(holm(np.array(p_values)))


@contextmanager
def _frozen_heap() -> Iterator[None]:
    """statsmodels' Holm (under :func:`analysis.stats.holm`) calls ``gc.collect()`` on every
    call, which scans the whole heap: 0.2 s in a process that has loaded numba, scipy and
    pandas, for a correction of three p-values. ``gc.freeze()`` sets the objects that exist
    now aside from the collector (what they are and when they are freed is unchanged), so
    the collection scans only what the tests create; ``gc.unfreeze()`` gives them back."""
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def pair_tests(study: Study, seed: int, start: int, count: int,
               participants: tuple[int, ...], balanced: bool) -> PairTests:
    """Replications ``start`` .. ``start + count - 1`` of ``study`` (with at least
    max(participants) participants) and the report's tests on their first N participants,
    for every N: one chunk of :func:`power`, a pure function of its arguments."""
    bank = build_bank(study, count, seed, start=start)
    _, yes = answers(bank, study.population)
    # a success is "yes" on a stimulus trial and "no" on a catch trial, as in the report
    correct = np.where(bank.catch[bank.cond], ~yes, yes)
    names = list(study.conditions)
    masks = [(bank.cond == c) & bank.analysed for c in range(len(names))]
    successes = np.stack([(correct & m).sum(-1) for m in masks], axis=-1)
    trials = np.stack([m.sum(-1) for m in masks], axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rates = successes / trials  # the report's successes / trials, bit for bit
    family, compared = report_pairs(study)
    col = {c: j for j, c in enumerate(names)}
    n_rep, shape = count, (count, len(participants), len(family))
    wilcoxon, mcnemar_p = np.full(shape, np.nan), np.full(shape, np.nan)
    if balanced:
        # trial k of condition c for a participant is its k-th presentation (the report's
        # "repetition"); every participant has the same count of each
        matched = [correct[m].reshape(n_rep, bank.cond.shape[1], -1) for m in masks]
    for q, (a, b) in enumerate(family):
        d = rates[..., col[a]] - rates[..., col[b]]
        for j, n in enumerate(participants):
            for r in range(n_rep):
                wilcoxon[r, j, q] = _signed_rank_p(tuple(np.sort(d[r, :n])))
        if balanced:
            sa, sb = matched[col[a]], matched[col[b]]
            a_only = np.cumsum((sa & ~sb).sum(-1), axis=1)  # (R, P): blocks of the first N
            b_only = np.cumsum((~sa & sb).sum(-1), axis=1)
            for j, n in enumerate(participants):
                for r in range(n_rep):
                    mcnemar_p[r, j, q] = _mcnemar_p(int(a_only[r, n - 1]), int(b_only[r, n - 1]))

    def holm_over_family(p: np.ndarray) -> np.ndarray:
        out = np.full_like(p, np.nan)
        with _frozen_heap():
            for r, j in np.ndindex(p.shape[:2]):
                out[r, j] = _holm(tuple(p[r, j]))
        return out

    from analysis.stats import rank_biserial

    glmm_p, glmm_p_holm, slopes = _glmm_tests(yes, masks, names, family, participants)
    keep = [family.index(pair) for pair in compared]
    effect = np.full((count, len(participants), len(compared)), np.nan)
    difference = np.full_like(effect, np.nan)
    for q, (a, b) in enumerate(compared):
        d = rates[..., col[a]] - rates[..., col[b]]
        for j, n in enumerate(participants):
            effect[:, j, q] = rank_biserial(d[:, :n])
            difference[:, j, q] = 100 * d[:, :n].mean(axis=1)
    return PairTests(glmm_p=glmm_p[..., keep], glmm_p_holm=glmm_p_holm[..., keep],
                     glmm_slopes=slopes,
                     wilcoxon_p=wilcoxon[..., keep],
                     wilcoxon_p_holm=holm_over_family(wilcoxon)[..., keep],
                     mcnemar_p=mcnemar_p[..., keep],
                     mcnemar_p_holm=(holm_over_family(mcnemar_p) if balanced
                                     else mcnemar_p)[..., keep],
                     rank_biserial=effect, mean_difference_pct=difference)


def _glmm_tests(yes, masks, names, family, participants):
    """The report's GLMM on the stimulus trials of every replication and N (a batch of
    R x len(N) data sets, the participants after the N-th given no trials): Holm-adjusted
    likelihood-ratio p per pair of ``family``, and whether the random condition effects
    were kept. Each data set's fit depends on its own counts only."""
    from analysis.mixed_model import Counts, condition_tests

    stimulus = list(dict.fromkeys(c for pair in family for c in pair))
    count, n_max = yes.shape[0], yes.shape[1]
    shape = (count, len(participants), len(family))
    if not family:
        return np.full(shape, np.nan), np.full(shape, np.nan), np.zeros(shape[:2], bool)
    columns = [names.index(c) for c in stimulus]
    k_yes = np.stack([(yes & masks[c]).sum(-1) for c in columns], -1).astype(float)
    k_n = np.stack([masks[c].sum(-1) for c in columns], -1).astype(float)  # (R, P, K)
    first = np.arange(n_max)[None, :, None] < np.array(participants)[:, None, None]  # (J,P,1)
    y = np.where(first[None], k_yes[:, None], 0.0).reshape(-1, n_max, len(stimulus))
    n = np.where(first[None], k_n[:, None], 0.0).reshape(-1, n_max, len(stimulus))
    result = condition_tests(Counts(yes=y, n=n, conditions=tuple(stimulus)))
    return (result.pair_p.reshape(shape), result.pair_p_holm.reshape(shape),
            (result.structure == "slopes").reshape(shape[:2]))


def concat(parts: Sequence[PairTests]) -> PairTests:
    return PairTests(**{k: np.concatenate([getattr(p, k) for p in parts])
                        for k in PairTests.__dataclass_fields__})


