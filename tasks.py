#!/usr/bin/env python3
"""One entry point that needs only Python 3.11+: it creates (or reuses) ./.venv, installs
psychoclick into it when pyproject.toml changed, then runs the task.

    python3 tasks.py study   # the paper's study end to end (session, report)
    python3 tasks.py test    # the test suite
    python3 tasks.py bench   # the benchmarks
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
PY = BIN / ("python.exe" if os.name == "nt" else "python")
STAMP = VENV / ".psychoclick-installed"


def ensure_env() -> Path:
    if sys.version_info < (3, 11):  # noqa: UP036 - this file runs under any python3
        sys.exit(f"psychoclick needs Python 3.11 or newer (this is {sys.version.split()[0]})")
    if not PY.exists():
        print(f"creating {VENV} ...", flush=True)
        venv.create(VENV, with_pip=True)
    want = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    if not STAMP.exists() or STAMP.read_text() != want:
        print("installing psychoclick and its dependencies into .venv ...", flush=True)
        subprocess.run([str(PY), "-m", "pip", "install", "-q", "--upgrade", "pip"], check=True)
        subprocess.run([str(PY), "-m", "pip", "install", "-q", "-e",
                        f"{ROOT}[test,bench,cluster]"], check=True)
        STAMP.write_text(want)
    return PY


def run(*cmd: str) -> int:
    print("+", " ".join(cmd), flush=True)
    return subprocess.run(cmd, cwd=ROOT).returncode


def study(args: list[str]) -> int:
    """The paper's study: a session of protocols/paper.yaml (with its rerun recording) and
    its statistics report, under sessions/."""
    py = str(ensure_env())
    return run(py, "-m", "psychoclick", "run", "protocols/paper.yaml", "--report", *args)


def test(args: list[str]) -> int:
    """The suite on up to four worker processes (pytest-xdist: its subprocess, browser and
    cluster tests spend much of their time waiting; 11 -> 5 min on 2 cores). Arguments go
    to pytest after ours, so ``-n 0`` runs it in this one process."""
    py = str(ensure_env())
    workers = str(max(1, min(4, os.cpu_count() or 1)))
    code = run(py, "-m", "pytest", "-n", workers, *args)
    if code == 5:  # pytest: no tests collected. Never let that pass as green.
        print("pytest collected no tests: failing", file=sys.stderr)
        return 1
    return code


def bench(args: list[str]) -> int:
    py = str(ensure_env())
    code = 0
    for script in sorted((ROOT / "benchmarks").glob("*.py")):
        code |= run(py, str(script), *args)
    return code


TASKS = {"study": study, "test": test, "bench": bench}

if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in TASKS:
        sys.exit(f"usage: python3 tasks.py {{{'|'.join(TASKS)}}} [args...]")
    sys.exit(TASKS[sys.argv[1]](sys.argv[2:]))
