"""``psychoclick power``: how many participants a study needs, and which stimulus makes its
effect detectable: the power of the report's tests (fixed designs: the GLMM's
likelihood-ratio test and the Wilcoxon test) or the precision of the threshold (adaptive
designs) against N, over a grid of protocol fields. The analysis is
:mod:`psychoclick.simulate.power`; this module only parses and prints."""

from __future__ import annotations

import argparse

from psychoclick.cli.arguments import (
    MAX_REPLICATES,
    executor,
    executor_help,
    finite_float,
    float_in,
    replicates,
    seed,
)

# psychoclick/cli/main.py repeats it (so that --help imports no module): the two must agree
HELP = ("power of the report's tests (or a threshold's precision) against the number of "
        "participants, over a grid of protocol fields")
EXAMPLES = """examples:
  psychoclick power protocols/paper.yaml --participants 4,6,8,10,12,16 --replicates 200 --out out/power
  psychoclick power protocols/paper.yaml --participants 4,8,12 --replicates 100 --grid stimulus.f2_n=0.5,0.7,1.0 --executor dask-local:2 --out out/power_f2
"""

#: participant counts: a paired test needs two, a study rarely has 1000; at most 50 counts
MIN_PARTICIPANTS, MAX_PARTICIPANTS, MAX_COUNTS = 2, 1_000, 50
#: participant sessions simulated in all (replicates x largest N x grid points), the bound
#: of psychoclick replicate
MAX_SESSIONS = 1_000_000


def fraction(text: str) -> float:
    """A probability strictly between 0 and 1 (alpha, a power)."""
    v = finite_float(text)
    if not 0 < v < 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1) (got {v:g})")
    return v


def participant_counts(text: str) -> tuple[int, ...]:
    """``4,6,8`` -> (4, 6, 8): distinct counts in [2, 1000], sorted."""
    try:
        counts = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be integers separated by commas, e.g. "
                                         f"4,6,8,10 (got {text!r})") from None
    if not counts or len(counts) > MAX_COUNTS:
        raise argparse.ArgumentTypeError(f"must list 1 to {MAX_COUNTS} counts "
                                         f"(got {len(counts)})")
    bad = [k for k in counts if not MIN_PARTICIPANTS <= k <= MAX_PARTICIPANTS]
    if bad:
        raise argparse.ArgumentTypeError(f"every count must be in [{MIN_PARTICIPANTS}, "
                                         f"{MAX_PARTICIPANTS}] (got {bad[0]})")
    if len(set(counts)) != len(counts):
        raise argparse.ArgumentTypeError(f"counts must differ (got {text!r})")
    return tuple(sorted(counts))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("protocol", metavar="PROTOCOL", help="protocol YAML file")
    parser.add_argument("--participants", type=participant_counts, required=True,
                        metavar="N1,N2,...",
                        help=f"participant counts N to evaluate, each in [{MIN_PARTICIPANTS}, "
                             f"{MAX_PARTICIPANTS}], at most {MAX_COUNTS} (required)")
    parser.add_argument("--replicates", type=replicates, required=True, metavar="R",
                        help=f"simulated replications per grid point, 1 to {MAX_REPLICATES}, "
                             f"and R x largest N x grid points at most {MAX_SESSIONS} "
                             f"(required)")
    parser.add_argument("--grid", action="append", metavar="FIELD=V1,V2,...",
                        help="a protocol field and its values, e.g. stimulus.f2_n=0.5,0.7,1.0 "
                             "(N for forces, m/s for set-points; repeatable: the grid is every "
                             "combination, at most 100 points; default: the protocol as it is)")
    parser.add_argument("--alpha", type=fraction, default=0.05, metavar="P",
                        help="significance level of the Holm-adjusted p-values, in (0, 1) "
                             "(default: %(default)s)")
    parser.add_argument("--target-power", type=fraction, default=0.8, metavar="P",
                        help="power (fraction in (0, 1)) the summary finds the smallest N for; "
                             "adaptive designs: the fraction of studies that must reach "
                             "--target-precision (default: %(default)s)")
    parser.add_argument("--target-precision", type=float_in(0.0, 10.0, low_open=True,
                                                            name="precision"),
                        default=0.1, metavar="F",
                        help="adaptive designs: the half-width of the threshold's 95 %% "
                             "interval as a fraction of the threshold, in (0, 10] "
                             "(default: %(default)s, i.e. +-10 %%)")
    parser.add_argument("--seed", type=seed, metavar="S",
                        help="master seed, an integer in [0, 2**63): replication r of every "
                             "grid point runs from replicate_seed(seed, r) (default: the "
                             "protocol's seed)")
    parser.add_argument("--executor", type=executor, metavar="SPEC", help=executor_help("local:2"))
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output directory (required; created if missing; must not be a "
                             "file)")


def run(args: argparse.Namespace) -> int:
    from psychoclick.errors import ParameterError
    from psychoclick.outputs import check_out_dir, output_files
    from psychoclick.progress import progress_bar
    from psychoclick.simulate.executors import choose, open_executor
    from psychoclick.simulate.power import POWER_FILES, PRECISION_FILES, PowerSettings, power
    from psychoclick.simulate.power_grid import load_grid, parse_grid

    check_out_dir(args.out)
    grid = load_grid(args.protocol, parse_grid(args.grid or []), seed=args.seed)
    adaptive = grid[0][1].adaptive is not None
    # every file is checked before the simulation, not after it (and again as written)
    output_files(args.out, *(PRECISION_FILES if adaptive else POWER_FILES))
    sessions = args.replicates * args.participants[-1] * len(grid)
    if sessions > MAX_SESSIONS:
        raise ParameterError(f"'replicates' x largest 'participants' x grid points must be at "
                             f"most {MAX_SESSIONS} (got {args.replicates} x "
                             f"{args.participants[-1]} x {len(grid)} = {sessions})")
    settings = PowerSettings(participants=args.participants, replicates=args.replicates,
                             seed=grid[0][1].seed, alpha=args.alpha,
                             target_power=args.target_power,
                             target_precision=args.target_precision)
    spec = choose(args.executor, None)
    # opened before the progress bar: a scheduler that does not answer fails first
    with open_executor(spec) as running, \
            progress_bar("replications", total=args.replicates * len(grid)) as advance:
        result = power(grid, settings, executor=running, progress=advance)
    result.summary["executor"] = str(spec)
    paths = result.write(args.out)
    _print(result)
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def _print(result) -> None:
    """summary.json in lines: the smallest N per comparison (procedure) and grid point.
    Plain lines, not a table: grid labels are long and must not be cut."""
    s = result.summary
    if result.kind == "power":
        print(f"{s['study']}: smallest N with power >= {s['target_power']:g} (Holm, alpha "
              f"{s['alpha']:g}; {s['replicates']} replications per point)")
        for r in s["results"]:
            n = r["smallest_n"]
            reached = ("not reached" if n is None
                       else f"N {'<=' if r['smallest_n_at_most'] else '='} {n} "
                            f"(power {r['power_at_smallest_n']:.2f})")
            w = r["smallest_n_wilcoxon"]
            wilcoxon = ("not reached" if w is None
                        else f"N {'<=' if r['smallest_n_wilcoxon_at_most'] else '='} {w}")
            print(f"  {r['grid']}  {r['condition_a']} vs {r['condition_b']}, {r['test']}: "
                  f"{reached}; {r['power_at_largest_n']:.2f} at N = {s['participants'][-1]}; "
                  f"Wilcoxon: {wilcoxon}")
    else:
        print(f"{s['study']}: smallest N whose 95 % interval of the {s['parameter']} threshold "
              f"is within +-{100 * s['target_precision']:g} % ({s['replicates']} replications "
              f"per point)")
        for r in s["results"]:
            median = "not reached" if r["smallest_n"] is None else f"N = {r['smallest_n']}"
            assured = ("not reached" if r["smallest_n_assured"] is None
                       else f"N = {r['smallest_n_assured']}")
            print(f"  {r['grid']}  {r['procedure']}: in the median study {median}, in "
                  f"{100 * s['target_power']:g} % of studies {assured}; half-width "
                  f"{100 * r['relative_half_width_at_largest_n']:.1f} % at N = "
                  f"{s['participants'][-1]}")
