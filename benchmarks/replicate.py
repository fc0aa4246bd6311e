"""Benchmark of issue 4: 1000 replications of the paper's study in <= 60 s on 2 cores.

Each replication is the paper's study (10 participants x 10 presentations x C0/C1/C2 = 300
presses) through the device's feature path and the participant model, then the Table 1
statistics and the paired C1 vs C2 test (:func:`psychoclick.simulate.replicate.replicate`). The
total is end to end: worker start-up, simulation, answers, tests.

It also times a subset on one worker (one process, one compiled thread; best of
``--best-of``), checks that the subset's rows equal the first rows of the parallel run
(replication r depends only on ``replicate_seed(seed, r)``), and prints the speed-up.
Other jobs on the machine make timings fluctuate: rerun, or raise ``--best-of``.

    python benchmarks/replicate.py [--replicates 1000] [--workers 2] [--subset 100]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

PRESSES_PER_REPLICATION = 300


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--subset", type=int, default=100,
                        help="replications timed on a single worker")
    parser.add_argument("--best-of", type=int, default=3, help="repeats of the subset timing")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget-s", type=float, default=60.0)
    args = parser.parse_args(argv)

    import numba

    from psychoclick.simulate.calibration import paper_study
    from psychoclick.simulate.replicate import replicate

    study = paper_study()
    presses = len(study.participant_ids) * len(study.design.conditions) * study.design.repetitions
    assert presses == PRESSES_PER_REPLICATION, presses
    print(f"{args.replicates} replications x {presses} presses, {args.workers} workers, "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")

    t0 = time.perf_counter()
    par = replicate(study, args.replicates, args.seed, workers=args.workers)
    total = time.perf_counter() - t0

    # one worker: this process, one compiled thread (as each worker runs)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    replicate(study, 2, args.seed, workers=1)  # load the compiled functions first
    single = []
    for _ in range(max(args.best_of, 1)):
        t0 = time.perf_counter()
        sub = replicate(study, args.subset, args.seed, workers=1)
        single.append(time.perf_counter() - t0)
    numba.set_num_threads(threads)
    same = sub.table.equals(par.table.iloc[: args.subset].reset_index(drop=True))

    per_rep = total / args.replicates
    per_rep_single = min(single) / args.subset
    print(f"total                {total:8.2f} s   (budget {args.budget_s:.0f} s: "
          f"{'ok' if total <= args.budget_s else 'OVER'})")
    print(f"per replication      {per_rep * 1e3:8.2f} ms")
    print(f"presses per second   {args.replicates * presses / total:8.0f}")
    print(f"single worker        {min(single):8.2f} s for {args.subset} replications "
          f"(best of {len(single)}: {', '.join(f'{s:.2f}' for s in single)}), "
          f"{per_rep_single * 1e3:.2f} ms each")
    print(f"speed-up             {per_rep_single / per_rep:8.2f} x with {args.workers} workers "
          f"(single-worker time per replication / parallel)")
    print(f"subset rows equal the parallel run's: {'yes' if same else 'NO'}")
    power = par.summary["test"]["power"]
    print(f"power of C1 vs C2 at alpha 0.05: {power:.3f}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
