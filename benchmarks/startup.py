"""Benchmark: start-up time of the command line (issue 12, item 5).

    python benchmarks/startup.py

Median of 5 wall times, each a fresh process of this Python, of ``python -c pass`` (the
interpreter alone), ``python -m psychoclick --help`` (the command table: imports no command
module) and ``python -m psychoclick validate protocols/paper.yaml`` (pydantic and yaml, not
numba, scipy or pandas), printed in seconds and as ratios to ``python -c pass``, against a
0.5 s budget each. Then the third-party packages that ``validate`` imports, since that is
what its time is made of.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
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


def wall_time_s(args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *args], check=True, cwd=ROOT, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> int:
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
