"""Benchmark: the paper's study end to end, and how it grows (issues 5, 6 and 15).

    python benchmarks/session.py [--participants 10 20 40] [--repeat N] [--modes no rerun]

Runs protocols/paper.yaml (330 trials with the practice for 10 participants), and the same
protocol with 20 and 40 participants, through ``psychoclick run`` in a fresh process each,
without and with the rerun recording, in a temporary directory. For each run it prints the
wall time and the child's peak RSS (``os.wait4``: that process's own ``ru_maxrss``), as
ratios to the 10-participant run of the same kind, the rerun time as a ratio to the
``--no-rerun`` time, and the sizes of traces.parquet and recording.rrd; then the issue-15
targets against what was measured. With ``--repeat N`` each run is made N times (the runs
interleaved) and the least wall time and the largest peak RSS are kept: on a loaded machine
the least time is the closest to the cost. Asserts nothing: timings depend on the load.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "protocols" / "paper.yaml"
#: issue 15: the paper study without rerun under this peak RSS, 40 participants within
#: this factor of it, the rerun overhead at most this factor, the recording at most this size
RSS_TARGET_MB = 350.0
GROWTH_TARGET = 1.1
RERUN_TIME_TARGET = 1.5
RECORDING_TARGET_MB = 30.0


@dataclass(frozen=True, kw_only=True)
class Run:
    participants: int
    rerun: bool
    wall_s: float
    peak_rss_mb: float
    traces_mb: float
    recording_mb: float


def protocol_with(participants: int, directory: Path) -> Path:
    """protocols/paper.yaml with ``participants`` participants (the same population)."""
    document = yaml.safe_load(PAPER.read_text())
    document["participants"]["count"] = participants
    document["name"] = f"paper{participants}"
    path = directory / f"paper{participants}.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def run(protocol: Path, out: Path, *, rerun: bool) -> tuple[float, float, Path]:
    """(wall s, peak RSS MB, session dir) of one ``psychoclick run`` in a fresh process."""
    cmd = [sys.executable, "-m", "psychoclick", "run", str(protocol), "--out", str(out)]
    if not rerun:
        cmd.append("--no-rerun")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.perf_counter()
    child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    # wait4: this child's own resource usage (RUSAGE_CHILDREN would be the max over all)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - t0
    child.returncode = os.waitstatus_to_exitcode(status)
    if child.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({child.returncode}): "
                         f"{child.stderr.read().decode()[-500:]}")
    child.stderr.close()
    session = next(p for p in out.iterdir() if p.is_dir() and not p.name.startswith("."))
    return wall, usage.ru_maxrss / 1e3, session  # ru_maxrss is in kB on Linux


def size_mb(path: Path) -> float:
    return path.stat().st_size / 1e6 if path.exists() else 0.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, nargs="+", default=[10, 20, 40])
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--modes", nargs="+", choices=("no", "rerun"), default=["no", "rerun"])
    args = parser.parse_args(argv)
    counts = sorted(set(args.participants))
    modes = [m == "rerun" for m in ("no", "rerun") if m in args.modes]
    best: dict[tuple[int, bool], Run] = {}
    with tempfile.TemporaryDirectory(prefix="psychoclick-bench-") as tmp:
        tmp = Path(tmp)
        run(protocol_with(counts[0], tmp), tmp / "warm", rerun=False)  # numba cache, imports
        for k in range(args.repeat):
            for n in counts:
                protocol = protocol_with(n, tmp)
                for rerun in modes:
                    out = tmp / f"{n}-{'rerun' if rerun else 'no-rerun'}-{k}"
                    wall, rss, session = run(protocol, out, rerun=rerun)
                    this = Run(participants=n, rerun=rerun, wall_s=wall, peak_rss_mb=rss,
                               traces_mb=size_mb(session / "traces.parquet"),
                               recording_mb=size_mb(session / "recording.rrd"))
                    old = best.get((n, rerun), this)
                    best[(n, rerun)] = Run(**{**this.__dict__, "wall_s": min(old.wall_s, wall),
                                              "peak_rss_mb": max(old.peak_rss_mb, rss)})
                    print(f"  ran {n} participants, {'rerun' if rerun else 'no rerun'}: "
                          f"{wall:.1f} s, {rss:.0f} MB", file=sys.stderr, flush=True)
    runs = [best[(n, rerun)] for n in counts for rerun in modes]

    by = {(r.participants, r.rerun): r for r in runs}
    first = counts[0]
    print(f"{'participants':>12} {'recording':>9} {'wall s':>7} {'x' + str(first):>6} "
          f"{'peak MB':>8} {'x' + str(first):>6} {'rerun/no':>8} {'traces MB':>9} {'rrd MB':>7}")
    for r in runs:
        base = by[(first, r.rerun)]
        overhead = (f"{r.wall_s / by[(r.participants, False)].wall_s:8.2f}"
                    if r.rerun and (r.participants, False) in by else " " * 8)
        print(f"{r.participants:>12} {'rerun' if r.rerun else 'no':>9} {r.wall_s:7.1f} "
              f"{r.wall_s / base.wall_s:6.2f} {r.peak_rss_mb:8.0f} "
              f"{r.peak_rss_mb / base.peak_rss_mb:6.2f} {overhead} {r.traces_mb:9.1f} "
              f"{r.recording_mb:7.1f}")
    paper, paper_rr = by.get((10, False)), by.get((10, True))
    if paper:
        print(f"paper study, no rerun: peak {paper.peak_rss_mb:.0f} MB (target < "
              f"{RSS_TARGET_MB:.0f} MB: {paper.peak_rss_mb / RSS_TARGET_MB:.2f}x)")
    if paper and paper_rr:
        print(f"paper study, rerun: {paper_rr.wall_s / paper.wall_s:.2f}x the no-rerun time "
              f"(target <= {RERUN_TIME_TARGET}x), recording {paper_rr.recording_mb:.1f} MB "
              f"(target <= {RECORDING_TARGET_MB:.0f} MB: "
              f"{paper_rr.recording_mb / RECORDING_TARGET_MB:.2f}x)")
    for rerun in modes:
        if (40, rerun) in by and (10, rerun) in by:
            ratio = by[(40, rerun)].peak_rss_mb / by[(10, rerun)].peak_rss_mb
            print(f"40 participants vs 10, {'rerun' if rerun else 'no rerun'}: peak RSS "
                  f"{ratio:.2f}x (target <= {GROWTH_TARGET}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
