"""Benchmark of issue 16: the power analysis on local processes and on a Dask LocalCluster.

1. The same power analysis (the paper's protocol, N = 4..16, ``--replicates`` replications)
   on ``local:W`` and on ``dask-local:W`` in this process, each executor started once and
   warmed up (its workers have loaded the compiled functions), then timed in turn (best of
   ``--best-of``):
   replications per second and per core, the ratio dask / local, the Dask overhead per task
   (the difference of the two times over the number of tasks, and directly: empty tasks
   through each executor), the cluster's start-up apart. The two tables must be equal.
2. How the time grows with N: the largest N of 4, 8 and 16 (local), as a ratio to N = 4.
3. How the time grows with the grid: 1, 2 and 4 grid points over f2 (local), as a ratio to
   one point.

Other jobs on the machine make timings fluctuate: rerun, or raise ``--replicates``.

    python benchmarks/power.py [--replicates 100] [--workers 2] [--best-of 2]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "protocols" / "paper.yaml"


def _noop(k: int) -> int:
    return k


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=100,
                        help="replications per grid point in part 1 (default: 100)")
    parser.add_argument("--workers", type=int, default=2, help="processes (default: 2)")
    parser.add_argument("--best-of", type=int, default=2,
                        help="timed runs of part 1 on each executor (default: 2)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    from psychoclick.simulate.executors import open_executor, parse_executor
    from psychoclick.simulate.pool import map_chunks
    from psychoclick.simulate.power import PowerSettings, chunk_bounds, power
    from psychoclick.simulate.power_grid import load_grid, parse_grid

    w = args.workers
    paper = load_grid(PAPER, ())
    full = PowerSettings(participants=(4, 6, 8, 10, 12, 16), replicates=args.replicates,
                         seed=args.seed)
    warm = PowerSettings(participants=(4,), replicates=2 * w, seed=args.seed + 1)
    tasks = len(chunk_bounds(args.replicates, w))
    print(f"paper protocol, N = 4..16, {args.replicates} replications of 16 participants, "
          f"{w} workers, {tasks} tasks; {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.2f}")

    local, dask = f"local:{w}", f"dask-local:{w}"
    results, seconds, startup, overhead = {}, {}, {}, {}
    with contextlib.ExitStack() as stack:
        running = {}
        for name in (local, dask):
            t0 = time.perf_counter()
            running[name] = stack.enter_context(open_executor(parse_executor(name)))
            power(paper, warm, executor=running[name])  # workers up, compiled code loaded
            startup[name] = time.perf_counter() - t0
        # both stay open (idle processes cost no CPU) and run in turn, best of --best-of:
        # the load of other jobs falls on both alike
        for _ in range(max(args.best_of, 1)):
            for name, ex in running.items():
                res, t = _timed(lambda ex=ex: power(paper, full, executor=ex))
                results[name] = res
                seconds[name] = min(t, seconds.get(name, float("inf")))
        n_empty = 200
        for name, ex in running.items():
            _, t = _timed(lambda ex=ex: map_chunks(_noop, [(k,) for k in range(n_empty)],
                                                  executor=ex))
            overhead[name] = t / n_empty
    same = results[local].table.equals(results[dask].table)
    print(f"{'executor':16} {'start-up s':>10} {'run s':>8} {'rep/s':>8} {'rep/s/core':>10} "
          f"{'empty task ms':>13}")
    for name in (local, dask):
        rate = args.replicates / seconds[name]
        print(f"{name:16} {startup[name]:10.2f} {seconds[name]:8.2f} {rate:8.2f} "
              f"{rate / w:10.2f} {1e3 * overhead[name]:13.2f}")
    print(f"dask / local run time     {seconds[dask] / seconds[local]:8.3f} x")
    print(f"Dask overhead per task    {1e3 * (seconds[dask] - seconds[local]) / tasks:8.1f} ms "
          f"(run-time difference / {tasks} tasks; empty tasks: "
          f"{1e3 * (overhead[dask] - overhead[local]):.2f} ms more than local)")
    print(f"tables equal on both executors: {'yes' if same else 'NO'}")

    with open_executor(parse_executor(f"local:{w}")) as ex:
        power(paper, warm, executor=ex)
        print("growth with the largest N (local, "
              f"{args.replicates} replications):")
        base = None
        for counts in ((4,), (4, 6, 8), (4, 6, 8, 10, 12, 16)):
            s = PowerSettings(participants=counts, replicates=args.replicates, seed=args.seed)
            _, t = _timed(lambda s=s: power(paper, s, executor=ex))
            base = base or t
            print(f"  N up to {counts[-1]:2d}: {t:6.2f} s  {t / base:5.2f} x N = 4  "
                  f"({1e3 * t / (args.replicates * counts[-1]):.2f} ms per participant "
                  f"replication)")
        reps = max(args.replicates // 2, 1)
        print(f"growth with the grid (local, {reps} replications, N up to 8):")
        base = None
        for values in ("0.7", "0.55,0.7", "0.45,0.55,0.7,1.0"):
            grid = load_grid(PAPER, parse_grid([f"stimulus.f2_n={values}"]))
            s = PowerSettings(participants=(4, 6, 8), replicates=reps, seed=args.seed)
            _, t = _timed(lambda grid=grid, s=s: power(grid, s, executor=ex))
            base = base or t
            print(f"  {len(grid)} grid point(s): {t:6.2f} s  {t / base:5.2f} x one point")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
