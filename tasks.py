#!/usr/bin/env python3
"""One entry point that needs only Python 3.11+: it creates (or reuses) ./.venv, installs
psychoclick into it when pyproject.toml changed, compiles the simulation for the shipped
protocols when its sources changed (``psychoclick warmup``), then runs the task.

    python3 tasks.py study   # the paper's study end to end (session, report)
    python3 tasks.py test    # the test suite
    python3 tasks.py bench   # the benchmarks
    python3 tasks.py lint    # ruff check .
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
WARM_STAMP = VENV / ".psychoclick-warm"


def warm_key() -> str:
    """What the compiled simulation in numba's on-disk cache depends on: the install, where
    the cache is (NUMBA_CACHE_DIR), the shipped protocols, and each source file that numba
    compiles from, stamped as numba stamps it (modification time and size: a file touched
    by a checkout is compiled anew, whatever its content)."""
    h = hashlib.sha256()
    h.update(STAMP.read_bytes() if STAMP.exists() else b"")
    h.update(os.environ.get("NUMBA_CACHE_DIR", "").encode() + b"\0")
    for path in sorted((ROOT / "psychoclick").rglob("*.py")):
        if b"numba" in path.read_bytes():
            st = path.stat()
            h.update(f"{path.relative_to(ROOT)} {st.st_mtime_ns} {st.st_size}\n".encode())
    for path in sorted((ROOT / "protocols").glob("*.yaml")):
        h.update(path.read_bytes())
    return h.hexdigest()


def warm_up(py: Path) -> None:
    """``psychoclick warmup`` of the shipped protocols when what it compiled changed: the
    first session then loads the kernels from numba's cache instead of compiling them
    (two thirds of a first run's time otherwise). A second call with nothing changed is a
    stamp check."""
    key = warm_key()
    if WARM_STAMP.exists() and WARM_STAMP.read_text() == key:
        return
    code = run(str(py), "-m", "psychoclick", "warmup")  # the shipped protocols: protocols/
    if code:
        sys.exit(f"psychoclick warmup failed (exit {code})")
    WARM_STAMP.write_text(key)


def ensure_env(*, warm: bool = True) -> Path:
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
    if warm:
        warm_up(PY)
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


def lint(args: list[str]) -> int:
    """ruff check . (the rules in pyproject.toml); arguments go to ruff."""
    ensure_env(warm=False)
    return run(str(BIN / "ruff"), "check", ".", *args)


TASKS = {"study": study, "test": test, "bench": bench, "lint": lint}

if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in TASKS:
        sys.exit(f"usage: python3 tasks.py {{{'|'.join(TASKS)}}} [args...]")
    sys.exit(TASKS[sys.argv[1]](sys.argv[2:]))
