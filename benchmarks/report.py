"""Time ``analysis.report.report`` on synthetic sessions against the issue-7 budgets.

    .venv/bin/python benchmarks/report.py

Budgets: a 300-trial session in <= 5 s, 100 pooled sessions (30,000 trials) in <= 30 s. Each
case builds its sessions in a temporary directory, then times one ``report()`` call (data
loading, every statistic, figures, CSV/JSON/HTML/Markdown) in this process, after a warm-up
report so that module imports (about 2 s for scipy, statsmodels and matplotlib) are counted
once, separately. Prints the times and their ratio to the budget; asserts nothing.

Then the growth of memory (issue 15): the peak RSS of ``psychoclick report`` in a fresh
process (``os.wait4``: that child's own ``ru_maxrss``) on 10 and on 100 pooled sessions,
and their ratio.
"""

from __future__ import annotations

import os
import subprocess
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


def _peak_rss_mb(directories: list[Path], out: Path) -> tuple[float, float]:
    """(wall s, peak RSS MB) of ``psychoclick report --out OUT DIRS...`` in a fresh process."""
    root = Path(__file__).resolve().parents[1]
    cmd = [sys.executable, "-m", "psychoclick", "report", "--out", str(out), *map(str, directories)]
    start = time.perf_counter()
    child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             env={**os.environ, "PYTHONPATH": str(root)})
    _, status, usage = os.wait4(child.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd[:6])} ... failed")
    return time.perf_counter() - start, usage.ru_maxrss / 1e3  # kB on Linux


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

        print("peak RSS of `psychoclick report` in a fresh process:")
        peaks = {}
        for count in (10, 100):
            wall, peaks[count] = _peak_rss_mb(same[:count], root / f"rss-{count}")
            print(f"  {count:>3} sessions pooled: {wall:6.2f} s, peak {peaks[count]:6.0f} MB, "
                  f"ratio to 10 sessions {peaks[count] / peaks[10]:5.2f}")


if __name__ == "__main__":
    main()
