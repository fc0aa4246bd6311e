"""Many independent replications of a study, and the power of its test.

Replication r runs the whole study again with seed :func:`~psychoclick.simulate.calibration.replicate_seed`
(seed, r): K new participants drawn from the study's population, each pressing through the
real device feature path (:meth:`~psychoclick.device.simulated.SimulatedDevice.feature_arrays`, the
numbers of a full session) and answering by the participant model. Per replication it
reports what Table 1 reports, the median, sample std (ddof=1) and mean success rate (%) of
each condition across participants, and the p-value of the paired test of the first two
non-catch conditions on the participants' success rates (C1 vs C2 for the paper; Wilcoxon
signed-rank, :func:`analysis.stats.paired_success_test`). The summary gives each statistic's
5/50/95 % quantiles and mean over replications, the percentile of the protocol's reference
value among them, and the power of the test at alpha = 0.05 (the fraction of replications
with p < 0.05).

Replications are independent given their seeds, so they run in chunks on
``workers`` processes (:func:`~psychoclick.simulate.calibration.build_bank`) and the table does not
depend on the number of workers or the chunking. The workers start from a fresh server
process ("forkserver"), not by forking the caller (unsafe once numba's OpenMP threads have
run), so a script that calls :func:`replicate` with workers > 1 needs the usual
``if __name__ == "__main__":`` guard.

``executor=`` runs them on a Dask cluster instead (:mod:`psychoclick.simulate.executors`),
with the same table.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from psychoclick.errors import ParameterError, require
from psychoclick.experiment.study import Study
from psychoclick.outputs import make_out_dir, output_files
from psychoclick.simulate.calibration import (
    STATS,
    build_bank,
    replicate_seed,
    replicate_stats,
    success_rates,
)
from psychoclick.simulate.summary import percentile_of, quantiles

ALPHA = 0.05
#: what :meth:`ReplicationResult.write` writes in its directory
FILES = ("replicates.csv", "summary.json")
TEST_METHOD = "Wilcoxon signed-rank on the participants' success rates (exact, paired)"


def paired_test(rates_a: np.ndarray, rates_b: np.ndarray) -> float:
    """p-value of the paired test of two conditions (one rate per participant)."""
    from analysis.stats import paired_success_test

    return float(paired_success_test(np.asarray(rates_a, float), np.asarray(rates_b, float)))


@dataclass(frozen=True, kw_only=True)
class ReplicationResult:
    """``table``: one row per replication (the columns of replicates.csv); ``summary``: the
    content of summary.json."""

    table: pd.DataFrame
    summary: dict

    def write(self, out: str | Path) -> tuple[Path, Path]:
        """replicates.csv and summary.json in ``out`` (created if missing); raises
        OutputPathError, writing nothing, if either would land outside ``out``."""
        csv, js = output_files(out, *FILES)
        make_out_dir(out)
        self.table.to_csv(csv, index=False)
        js.write_text(json.dumps(self.summary, indent=2) + "\n")
        return csv, js


def tested_pair(study: Study) -> tuple[str, str] | None:
    """The conditions the replication tests: the first two non-catch ones, in study order."""
    names = [c for c, spec in study.conditions.items() if not spec.condition.catch]
    return (names[0], names[1]) if len(names) >= 2 else None


def with_participants(study: Study, k: int) -> Study:
    """The study with K participants: its own first, then new ids (every participant is
    drawn from its position in the list, so the ids only name them)."""
    ids = list(study.participant_ids[:k])
    j = 1
    while len(ids) < k:
        pid = f"R{j:03d}"
        if pid not in ids:
            ids.append(pid)
        j += 1
    return replace(study, participant_ids=tuple(ids))


def column(condition: str, stat: str) -> str:
    return f"{condition}_{stat}_pct"


def replicate(study: Study, replicates: int, seed: int, *, participants: int | None = None,
              workers: int = 2, progress=None, reference: dict | None = None,
              executor=None) -> ReplicationResult:
    """``replicates`` replications of ``study`` from ``seed`` with ``participants`` new
    participants each (default: the study's count), on ``executor`` (an
    :mod:`~psychoclick.simulate.executors` spec or open executor; default ``local:workers``).

    ``progress(n)`` is called as replications complete; ``reference`` is a table
    ``{condition: {median_pct, std_pct, mean_pct}}`` (any subset) whose values the summary
    places among the replications."""
    require(replicates >= 1, f"'replicates' must be >= 1 (got replicates={replicates})")
    k = len(study.participant_ids) if participants is None else participants
    require(k >= 2, f"'participants' must be >= 2 (got participants={k})")
    require(workers >= 1, f"'workers' must be >= 1 (got workers={workers})")
    if study.adaptive is not None:
        raise ParameterError("replicate needs a fixed trial list: an adaptive design chooses "
                             "each trial from the answers (use a parametric design)")
    st = with_participants(study, k)
    bank = build_bank(st, replicates, seed, workers=workers, executor=executor,
                      progress=progress)
    rates = success_rates(bank, st.population)
    stats = replicate_stats(rates, bank.conditions)
    table = pd.DataFrame({"replicate": np.arange(replicates),
                          "seed": [replicate_seed(seed, r) for r in range(replicates)]})
    for c in bank.conditions:
        for s in STATS:
            table[column(c, s)] = stats[c][s]
    pair = tested_pair(st)
    p_col = None
    if pair is not None:
        a, b = (bank.conditions.index(c) for c in pair)
        p_col = f"p_{pair[0]}_vs_{pair[1]}"
        table[p_col] = [paired_test(rates[r, :, a], rates[r, :, b]) for r in range(replicates)]
    return ReplicationResult(table=table, summary=_summary(st, table, seed, k, pair, p_col,
                                                            reference or {}))


def _summary(study: Study, table: pd.DataFrame, seed: int, k: int,
             pair: tuple[str, str] | None, p_col: str | None, reference: dict) -> dict:
    unknown = sorted(set(reference) - set(study.conditions))
    if unknown:
        raise ParameterError(f"the reference table names unknown condition(s) {unknown} "
                             f"(conditions: {list(study.conditions)})")
    statistics = {}
    for c in study.conditions:
        for s in STATS:
            col = column(c, s)
            v = table[col].to_numpy()
            ref = reference.get(c, {}).get(f"{s}_pct")
            statistics[col] = {
                **quantiles(v), "mean": float(v.mean()),
                "reference": None if ref is None else float(ref),
                "percentile": None if ref is None else percentile_of(v, float(ref)),
            }
    test = None
    if p_col is not None:
        p = table[p_col].to_numpy()
        test = {"conditions": list(pair), "column": p_col, "method": TEST_METHOD,
                "alpha": ALPHA, "power": float(np.mean(p < ALPHA)), **quantiles(p, prefix="p_")}
    return {"study": study.name, "replicates": int(len(table)), "participants": k,
            "seed": int(seed), "statistics": statistics, "test": test}
