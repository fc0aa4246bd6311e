"""``psychoclick replicate``: N replications of a protocol, the distributions of its
statistics and the power of its test (fixed designs), or the predicted thresholds and trial
counts (adaptive designs). The simulation is :mod:`psychoclick.simulate.replicate` and
:mod:`psychoclick.simulate.adaptive_replicate`; this module only parses and prints."""

from __future__ import annotations

import argparse

from psychoclick.cli.arguments import (
    MAX_REPLICATES,
    MAX_WORKERS,
    executor,
    executor_help,
    int_in,
    replicates,
    seed,
    workers,
)
from psychoclick.errors import ParameterError, ProtocolError

HELP = ("simulate N replications of a protocol: distributions of the statistics and power of "
        "the test")
EXAMPLES = """examples:
  psychoclick replicate protocols/paper.yaml --replicates 200 --out out/replicate
  psychoclick replicate protocols/paper.yaml --replicates 100 --participants 20 --set stimulus.f2_n=0.5 --out out/r20
"""

#: new participants per replication: a paired test needs two, a study rarely has 1000
MIN_PARTICIPANTS, MAX_PARTICIPANTS = 2, 1_000
#: participant sessions simulated in all (replications x participants): what the bound of
#: --replicates allows for the paper's 10 participants
MAX_SESSIONS = 1_000_000
#: what an adaptive protocol's replications write
ADAPTIVE_FILES = ("thresholds.csv", "summary.json")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("protocol", metavar="PROTOCOL", help="protocol YAML file")
    parser.add_argument("--replicates", type=replicates, required=True, metavar="N",
                        help=f"number of replications of the whole study, 1 to "
                             f"{MAX_REPLICATES} (required)")
    parser.add_argument("--participants",
                        type=int_in(MIN_PARTICIPANTS, MAX_PARTICIPANTS, "participants"),
                        metavar="K",
                        help=f"new participants per replication, {MIN_PARTICIPANTS} to "
                             f"{MAX_PARTICIPANTS}, and replicates x participants at most "
                             f"{MAX_SESSIONS} (default: the protocol's count)")
    parser.add_argument("--seed", type=seed, metavar="S",
                        help="master seed, an integer in [0, 2**63): replication r runs from "
                             "replicate_seed(seed, r) (default: the protocol's seed)")
    parser.add_argument("--workers", type=workers, metavar="N",
                        help=f"worker processes on this machine, 1 to {MAX_WORKERS}: a synonym "
                             f"of --executor local:N (default: 2)")
    parser.add_argument("--executor", type=executor, metavar="SPEC", help=executor_help("local:2, or local:N with --workers N"))
    parser.add_argument("--set", action="append", metavar="FIELD=VALUE",
                        help="override a protocol field, e.g. --set stimulus.f2_n=0.5 "
                             "(repeatable; default: none)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output directory (required; created if missing; must not be a "
                             "file)")


def run(args: argparse.Namespace) -> int:
    from psychoclick.outputs import check_out_dir, output_files
    from psychoclick.progress import progress_bar
    from psychoclick.simulate.executors import choose, open_executor
    from psychoclick.simulate.replicate import FILES, replicate

    check_out_dir(args.out)
    study, reference = _load(args)
    # the files are checked before the simulation, not after it (and again as written)
    output_files(args.out, *(ADAPTIVE_FILES if study.adaptive is not None else FILES))
    k = args.participants or len(study.participant_ids)
    if args.participants is None and k > MAX_PARTICIPANTS:  # the protocol's own count
        raise ParameterError(f"{args.protocol}: the protocol has {k} participants, more than "
                             f"the {MAX_PARTICIPANTS} a replication simulates (--participants "
                             f"K sets fewer)")
    if args.replicates * k > MAX_SESSIONS:
        raise ParameterError(f"'replicates' x 'participants' must be at most {MAX_SESSIONS} "
                             f"(got replicates={args.replicates}, participants={k})")
    spec = choose(args.executor, args.workers)
    if study.adaptive is not None:
        return _run_adaptive(args, study, spec)
    # opened before the progress bar: a scheduler that does not answer fails first
    with open_executor(spec) as executor, \
            progress_bar("replications", total=args.replicates) as advance:
        result = replicate(study, args.replicates, study.seed, participants=args.participants,
                           executor=executor, progress=advance, reference=reference)
    csv, js = result.write(args.out)
    _print_replications(result.summary)
    print(f"wrote {csv} and {js}")
    return 0


def _load(args: argparse.Namespace):
    """(study, reference) of the protocol with the --set overrides. A value that is not
    YAML names its --set item; a protocol's errors, one per line in ``psychoclick
    validate``, are joined on one line here (the command reports one line)."""
    import yaml

    from psychoclick.experiment.protocol import load_study, parse_overrides

    overrides: dict[str, object] = {}
    for item in args.set or []:
        try:
            overrides.update(parse_overrides([item]))
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = "" if mark is None else f" at column {mark.column + 1}"
            problem = getattr(exc, "problem", None) or type(exc).__name__
            raise ProtocolError(f"--set {item!r}: the value is not valid YAML: "
                                f"{problem}{where}") from exc
    try:
        return load_study(args.protocol, seed=args.seed, overrides=overrides)
    except ProtocolError as exc:
        lines = str(exc).splitlines()
        if len(lines) <= 1:
            raise
        raise ProtocolError(f"{len(lines)} errors (psychoclick validate lists them): "
                            + "; ".join(lines), exc.issues) from exc


def _run_adaptive(args: argparse.Namespace, study, spec) -> int:
    """An adaptive protocol: predicted thresholds and trial counts (adaptive_replicate)."""
    import json

    from rich.console import Console
    from rich.table import Table

    from psychoclick.outputs import make_out_dir, output_files
    from psychoclick.progress import progress_bar
    from psychoclick.simulate.adaptive_replicate import predict
    from psychoclick.simulate.executors import open_executor

    with open_executor(spec) as executor, \
            progress_bar("replications", total=args.replicates) as advance:
        pred = predict(study, args.replicates, study.seed,
                       participants_per_replicate=args.participants,
                       executor=executor, progress=advance)
    thresholds, summary = output_files(args.out, *ADAPTIVE_FILES)
    make_out_dir(args.out)
    pred.table.to_csv(thresholds, index=False)
    summary.write_text(json.dumps(
        {"study": study.name, "replicates": args.replicates, "seed": study.seed,
         "parameter": study.adaptive.parameter, "procedures": pred.summary}, indent=2) + "\n")
    from analysis.labels import parameter_label

    label = parameter_label(study.adaptive.parameter)
    t = Table(title=f"{study.name}: predicted {label.axis_label} thresholds "
                    f"({args.replicates} replications)")
    unit = f" ({label.unit})" if label.unit else ""
    for col in ("procedure", "P", f"estimate{unit} (q05 q50 q95)", f"true q50{unit}",
                "trials q50"):
        t.add_column(col, justify="right")
    nan = float("nan")
    for name, q in pred.summary.items():
        th, tr, nt = q["threshold"], q["true_threshold"], q["n_trials"]
        t.add_row(name, f"{q['target_p']:.3f}",
                  f"{th.get('q05', nan):.3g} {th.get('q50', nan):.3g} {th.get('q95', nan):.3g}",
                  f"{tr.get('q50', nan):.3g}", f"{nt.get('q50', nan):.0f}")
    Console().print(t)
    print(f"wrote {thresholds} and {summary}")
    return 0


def _print_replications(s: dict) -> None:
    """The summary.json of a fixed design as a table, then the power of its test."""
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"{s['study']}: {s['replicates']} replications x {s['participants']} "
                    f"participants (success %)")
    for col in ("statistic", "q05", "q50", "q95", "mean", "reference", "percentile"):
        t.add_column(col, justify="right")
    for name, q in s["statistics"].items():
        ref = "" if q["reference"] is None else f"{q['reference']:.2f}"
        pct = "" if q["percentile"] is None else f"{q['percentile']:.0f}"
        t.add_row(name, f"{q['q05']:.2f}", f"{q['q50']:.2f}", f"{q['q95']:.2f}",
                  f"{q['mean']:.2f}", ref, pct)
    Console().print(t)
    if s["test"] is not None:
        a, b = s["test"]["conditions"]
        print(f"power of the paired {a} vs {b} test at alpha = {s['test']['alpha']}: "
              f"{s['test']['power']:.3f} (median p = {s['test']['p_q50']:.3g})")
