"""Benchmark: start-up time of the command line (issue 12, item 5) and of a first session
on a fresh install (issue 27, item 6).

    python benchmarks/startup.py [--no-cli] [--no-first-run]

Median of 5 wall times, each a fresh process of this Python, of ``python -c pass`` (the
interpreter alone), ``python -m psychoclick --help`` (the command table: imports no command
module) and ``python -m psychoclick validate protocols/paper.yaml`` (pydantic and yaml, not
numba, scipy or pandas), printed in seconds and as ratios to ``python -c pass``, against a
0.5 s budget each. Then the third-party packages that ``validate`` imports, since that is
what its time is made of.

Then ``psychoclick run protocols/paper.yaml --no-rerun``, each a fresh process: cold (a fresh
``NUMBA_CACHE_DIR``: every compiled stage is compiled in the run) and warm (the same cache,
run again), and the fresh install as ``tasks.py`` makes it: ``psychoclick warmup`` into
another fresh cache, then the first run and a warm one. Printed: each wall time, the first
run's over the warm run's (median of the two warm runs), against issue 27's 1.5x, and the
warmup's time, with the load average before and after (the figures are of the same
machine under the same load only if it did not change much).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 5
BUDGET_S = 0.5
PAPER = str(ROOT / "protocols" / "paper.yaml")
COMMANDS = {
    "python -c pass": ["-c", "pass"],
    "psychoclick --help": ["-m", "psychoclick", "--help"],
    "psychoclick validate protocols/paper.yaml": ["-m", "psychoclick", "validate", PAPER],
}

# runs the command in-process, then lists the top-level third-party packages it imported
_IMPORTS = """
import json, runpy, sys
sys.argv = ["psychoclick", "validate", sys.argv[1]]
try:
    runpy.run_module("psychoclick", run_name="__main__", alter_sys=True)
except SystemExit:
    pass
top = {m.split(".")[0] for m in sys.modules if not m.startswith("_")}
print("\\n" + json.dumps(sorted(top - set(sys.stdlib_module_names) - {"psychoclick", "analysis"})))
"""


def wall_time_s(args: list[str], env: dict | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *args], check=True, cwd=ROOT, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, env=env)
    return time.perf_counter() - t0


def cli_startup() -> None:
    for args in COMMANDS.values():  # warm the file cache and the byte-code
        wall_time_s(args)
    medians = {label: statistics.median(wall_time_s(args) for _ in range(REPEATS))
               for label, args in COMMANDS.items()}
    base = medians["python -c pass"]
    for label, t in medians.items():
        print(f"{label:42s} {t:6.3f} s  ({t / base:5.1f}x python -c pass; "
              f"budget {BUDGET_S} s: {t / BUDGET_S:.2f}x)")
    out = subprocess.run([sys.executable, "-c", _IMPORTS, PAPER], check=True, cwd=ROOT,
                         capture_output=True, text=True).stdout
    imported = json.loads(out.rstrip().rpartition("\n")[2])
    print(f"validate imports: {', '.join(imported) or 'no third-party package'}")


#: issue 27: a fresh install's first session takes at most this many times a warm one
FIRST_RUN_TARGET = 1.5


def first_run() -> None:
    """Cold and warm first sessions, each run in a fresh process with its own cache."""
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="psychoclick-startup-") as tmp:
        tmp = Path(tmp)

        def timed(label: str, cache: Path, *args: str) -> float:
            env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
            t = wall_time_s(["-m", "psychoclick", *args], env=env)
            print(f"  {label:44s} {t:7.1f} s", flush=True)
            return t

        def session(label: str, cache: Path) -> float:
            out = tmp / "sessions" / label.replace(" ", "-").replace(",", "")
            return timed(label, cache, "run", PAPER, "--no-rerun", "--out", str(out))

        print("psychoclick run protocols/paper.yaml --no-rerun, each a fresh process:")
        cold = session("cold (fresh NUMBA_CACHE_DIR, no warmup)", tmp / "cache-a")
        warm_a = session("warm (the same cache)", tmp / "cache-a")
        warmup = timed("psychoclick warmup (fresh NUMBA_CACHE_DIR)", tmp / "cache-b", "warmup")
        first = session("first run after the warmup", tmp / "cache-b")
        warm_b = session("warm (the same cache)", tmp / "cache-b")
    warm = statistics.median([warm_a, warm_b])
    print(f"  first run over warm (median of the 2 warm runs, {warm:.1f} s): "
          f"no warmup {cold / warm:.2f}x, after psychoclick warmup {first / warm:.2f}x "
          f"(target <= {FIRST_RUN_TARGET}x: {first / warm / FIRST_RUN_TARGET:.2f} of it); the "
          f"warmup {warmup:.1f} s, {warmup / (cold - warm):.2f}x what it saves the first run")
    print(f"  load average {load0:.1f} before, {os.getloadavg()[0]:.1f} after")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-cli", action="store_true", help="skip the command line's start-up")
    ap.add_argument("--no-first-run", action="store_true", help="skip the first sessions")
    args = ap.parse_args(argv)
    if not args.no_cli:
        cli_startup()
    if not args.no_first_run:
        first_run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
