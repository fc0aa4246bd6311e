"""Shared test helpers."""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the one wall-clock limit of the tests: a guard against a hang, not a speed check, so far
#: above any normal run time (a command of a few seconds alone, under a minute on a loaded
#: 2-core machine) that only a hang reaches it (issue 27 item 7; speed is measured in
#: benchmarks/, never asserted in a test)
HANG_S = 600
#: git-ignored: what the test setup installs (npm packages) and its locks
CACHE = ROOT / ".cache"
#: what the test setup installs when it is missing: Debian's Chromium for the report page
#: tests (apt-get, as root), the official BIDS validator for the export tests (npm)
CHROMIUM_PACKAGE = "chromium"
VALIDATOR_PACKAGE = "bids-validator@1"
#: lme4, the oracle of the GLMM tests (tests/analysis/test_glmm.py), from Debian (apt-get, as root)
R_PACKAGES = ("r-base-core", "r-cran-lme4")
NPM_CACHE = CACHE / "npm"
#: the reference firmware's tools (tests/firmware): a command on PATH -> its Debian package
FIRMWARE_TOOLS = {"cc": "gcc", "make": "make", "arm-none-eabi-gcc": "gcc-arm-none-eabi",
                  "qemu-system-arm": "qemu-system-arm"}
#: arm-none-eabi-gcc's C library, a package of its own
NEWLIB_PACKAGE = "libnewlib-arm-none-eabi"
VALIDATOR = NPM_CACHE / "node_modules" / ".bin" / "bids-validator"


def interrupt_after(count: int):
    """An ``on_trial`` callback for run_session that acts as Ctrl-C after ``count`` trials."""
    seen = {"n": 0}

    def on_trial(i: int, n: int) -> None:
        seen["n"] += 1
        if seen["n"] == count:
            raise KeyboardInterrupt

    return on_trial


class FuzzTally:
    """What the fuzz tests tried and how each case ended, printed as one table at the end of
    the run (tests/conftest.py): cases tried, one-line errors, tracebacks, hangs, data lost,
    and edits of a record that a command passed as valid ("blessed")."""

    OUTCOMES = ("one-line error", "traceback", "hang")

    def __init__(self) -> None:
        self.rows: dict[str, dict[str, int]] = {}

    def _row(self, kind: str) -> dict[str, int]:
        return self.rows.setdefault(kind, {"tried": 0, **dict.fromkeys(self.OUTCOMES, 0),
                                           "data lost": 0, "blessed edits": 0})

    def tried(self, kind: str, outcome: str | None = None) -> None:
        row = self._row(kind)
        row["tried"] += 1
        if outcome is not None:
            row[outcome] += 1

    def outcome_of(self, kind: str, returncode: int | None, stderr: str) -> str:
        """Classify a finished (or timed-out: returncode None) command and count it."""
        outcome = ("hang" if returncode is None else "traceback" if "Traceback" in stderr
                   else "one-line error")
        self.tried(kind, outcome)
        return outcome

    def lost(self, n: int, kind: str) -> None:
        self._row(kind)["data lost"] += n

    def blessed(self, n: int, kind: str) -> None:
        self._row(kind)["blessed edits"] += n

    def merge(self, rows: dict[str, dict[str, int]]) -> None:
        """Add another process's counts (a pytest-xdist worker's, tests/conftest.py)."""
        for kind, row in rows.items():
            mine = self._row(kind)
            for column, count in row.items():
                mine[column] = mine.get(column, 0) + count

    def table(self) -> list[str]:
        if not self.rows:
            return []
        cols = ["tried", *self.OUTCOMES, "data lost", "blessed edits"]
        width = max(len(k) for k in self.rows) + 2
        lines = ["fuzz: " + "case".ljust(width) + "".join(c.rjust(16) for c in cols)]
        total = dict.fromkeys(cols, 0)
        for kind, row in sorted(self.rows.items()):
            lines.append("fuzz: " + kind.ljust(width) + "".join(str(row[c]).rjust(16) for c in cols))
            for c in cols:
                total[c] += row[c]
        lines.append("fuzz: " + "total".ljust(width) + "".join(str(total[c]).rjust(16) for c in cols))
        return lines


FUZZ = FuzzTally()


@contextlib.contextmanager
def install_lock(name: str) -> Iterator[None]:
    """One installer at a time across the test processes (pytest-xdist workers): a second
    one waits, then finds the package installed. apt-get would fail on dpkg's lock, and two
    npm installs into one prefix can leave it broken."""
    CACHE.mkdir(parents=True, exist_ok=True)
    with open(CACHE / f"install-{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def firmware_packages_missing() -> tuple[list[str], list[str]]:
    """(commands not found, Debian packages that provide them) for the firmware tests;
    newlib is checked through arm-none-eabi-gcc (its libc.a)."""
    import subprocess

    missing = [t for t in FIRMWARE_TOOLS if shutil.which(t) is None]
    packages = [FIRMWARE_TOOLS[t] for t in missing]
    gcc = shutil.which("arm-none-eabi-gcc")
    if gcc is None:
        packages.append(NEWLIB_PACKAGE)
    else:
        libc = subprocess.run([gcc, "-print-file-name=libc.a"], capture_output=True, text=True)
        if not os.path.isabs(libc.stdout.strip()):
            missing.append("newlib (libc.a)")
            packages.append(NEWLIB_PACKAGE)
    return missing, packages


def setup_header() -> list[str]:
    """What the test setup will install, said before the run starts (tests/conftest.py):
    the installing fixtures may run in a pytest-xdist worker, whose output is not shown."""
    lines = []
    found = shutil.which("chromium")
    if found:
        lines.append(f"report page tests: headless Chromium {found}")
    elif hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("apt-get"):
        lines.append(f"report page tests: will install {CHROMIUM_PACKAGE} with apt-get "
                     "(chromium not found)")
    else:
        lines.append("report page tests: chromium not found and not root, they will be skipped")
    if shutil.which("Rscript"):
        lines.append(f"GLMM tests: lme4 through {shutil.which('Rscript')} (the oracle)")
    elif hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("apt-get"):
        lines.append(f"GLMM tests: will install {' '.join(R_PACKAGES)} with apt-get "
                     "(Rscript not found)")
    else:
        lines.append("GLMM tests: Rscript not found and not root, the lme4 comparisons will "
                     "be skipped")
    if VALIDATOR.exists():
        lines.append(f"BIDS export tests: {VALIDATOR_PACKAGE} from {NPM_CACHE}")
    elif shutil.which("npm"):
        lines.append(f"BIDS export tests: will install {VALIDATOR_PACKAGE} with npm into "
                     f"{NPM_CACHE}")
    else:
        lines.append("BIDS export tests: npm not found, the validator test will be skipped")
    missing, packages = firmware_packages_missing()
    if not missing:
        lines.append("firmware tests: " + ", ".join(shutil.which(t) for t in FIRMWARE_TOOLS))
    elif hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("apt-get"):
        lines.append(f"firmware tests: will install {' '.join(packages)} with apt-get "
                     f"({', '.join(missing)} not found)")
    else:
        lines.append(f"firmware tests: {', '.join(missing)} not found and not root, they will "
                     f"be skipped")
    return lines
