"""Benchmark: the paper's study end to end (issues 5 and 6).

    python benchmarks/session.py

Runs protocols/paper.yaml (330 trials with the practice) through ``psychoclick run`` in a
fresh process, without and with the rerun recording, in a temporary directory, and prints
the wall time and the session directory's size against the budgets (5 s without rerun,
20 s with it, 100 MB), as ratios.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BUDGETS = {"no_rerun": 5.0, "rerun": 20.0}


def size_mb(path: Path) -> float:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6


def run(extra: list[str], out: Path) -> tuple[float, Path]:
    cmd = [sys.executable, "-m", "psychoclick.cli.main", "run", str(ROOT / "protocols" / "paper.yaml"),
           "--out", str(out), *extra]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0, next(out.glob("paper-*"))


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run(["--no-rerun"], tmp / "warm")  # numba cache, imports
        for label, extra in (("no_rerun", ["--no-rerun"]), ("rerun", [])):
            t, session = run(extra, tmp / label)
            mb = size_mb(session)
            print(f"paper study, {label:8s}: {t:5.2f} s (budget {BUDGETS[label]:.0f} s: "
                  f"{t / BUDGETS[label]:.2f}x), session {mb:5.1f} MB (budget 100 MB: {mb / 100:.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
