"""Time ``analysis.report.report`` on synthetic sessions against the issue-7 budgets.

    .venv/bin/python benchmarks/report.py

Budgets: a 300-trial session in <= 5 s, 100 pooled sessions (30,000 trials) in <= 30 s. Each
case builds its sessions in a temporary directory, then times one ``report()`` call (data
loading, every statistic, figures, CSV/JSON/HTML/Markdown) in this process, after a warm-up
report so that module imports (about 2 s for scipy, statsmodels and matplotlib) are counted
once, separately. Prints the times and their ratio to the budget; asserts nothing.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

t_import = time.perf_counter()
from analysis.report import report  # noqa: E402
from analysis.synthetic import session_rows, write_session  # noqa: E402

IMPORT_S = time.perf_counter() - t_import
PARTICIPANTS = [f"P{i:02d}" for i in range(1, 11)]


def _paper_sessions(root: Path, count: int, *, distinct_participants: bool) -> list[Path]:
    """``count`` sessions of 10 participants x 3 conditions x 10 repetitions (300 trials)."""
    directories = []
    for index in range(count):
        participants = (
            [f"S{index:03d}{p}" for p in PARTICIPANTS] if distinct_participants else PARTICIPANTS
        )
        rows = session_rows(participants=participants, seed=index, session=f"s{index:03d}")
        directories.append(write_session(root / f"paper-{index:03d}", rows, seed=index))
    return directories


def _parametric_session(root: Path) -> list[Path]:
    """10 participants x 6 levels x 5 repetitions of C1, 300 trials (plus no catch trials)."""
    rng = np.random.default_rng(0)
    rows = []
    for participant in PARTICIPANTS:
        threshold = rng.lognormal(np.log(0.15), 0.2)
        for _ in range(5):
            for level in (0.05, 0.1, 0.15, 0.2, 0.25, 0.3):
                p_yes = 0.03 + 0.95 / (1 + np.exp(-(level - threshold) / 0.03))
                answer = "yes" if rng.random() < p_yes else "no"
                rows.append((participant, "C1", "u_b_m_s", level, answer))
    directory = root / "parametric"
    directory.mkdir()
    columns = ["participant", "condition", "stimulus_parameter", "stimulus_level", "response"]
    pd.DataFrame(rows, columns=columns).to_csv(directory / "trials.csv", index=False)
    return [directory]


def _time(label: str, directories: list[Path], budget_s: float, out: Path) -> None:
    start = time.perf_counter()
    result = report(directories, out=out)
    elapsed = time.perf_counter() - start
    n_trials = result.stats["data"]["n_analysed"]
    print(
        f"{label:<46} {n_trials:>6} trials  {elapsed:6.2f} s  "
        f"budget {budget_s:4.0f} s  ratio {elapsed / budget_s:5.2f}"
    )


def main() -> None:
    print(f"imports (scipy, statsmodels, matplotlib, analysis): {IMPORT_S:.2f} s")
    with tempfile.TemporaryDirectory(prefix="psychoclick-bench-") as tmp:
        root = Path(tmp)
        one = _paper_sessions(root / "one", 1, distinct_participants=False)
        report(one, out=root / "warm-up")  # first-call costs (font cache, lazy imports)
        _time("1 session (paper design)", one, 5.0, root / "out-1")
        _time(
            "1 session (parametric, 11 psychometric fits)",
            _parametric_session(root),
            5.0,
            root / "out-p",
        )
        same = _paper_sessions(root / "same", 100, distinct_participants=False)
        _time("100 sessions pooled, same 10 participants", same, 30.0, root / "out-100")
        distinct = _paper_sessions(root / "distinct", 100, distinct_participants=True)
        _time("100 sessions pooled, 1000 participants", distinct, 30.0, root / "out-100d")


if __name__ == "__main__":
    main()
