"""``psychoclick replicate``: N replications of a protocol, the distributions of its
statistics and the power of its test (fixed designs), or the predicted thresholds and trial
counts (adaptive designs). The simulation is :mod:`psychoclick.simulate.replicate` and
:mod:`psychoclick.simulate.adaptive_replicate`; this module only parses and prints."""

from __future__ import annotations

import argparse

from psychoclick.cli.arguments import positive_int

HELP = ("simulate N replications of a protocol: distributions of the statistics and power of "
        "the test")
EXAMPLES = """examples:
  psychoclick replicate protocols/paper.yaml --replicates 200 --out out/replicate
  psychoclick replicate protocols/paper.yaml --replicates 100 --participants 20 --set stimulus.f2_n=0.5 --out out/r20
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("protocol", metavar="PROTOCOL", help="protocol YAML file")
    parser.add_argument("--replicates", type=positive_int, required=True, metavar="N",
                        help="number of replications of the whole study (required)")
    parser.add_argument("--participants", type=positive_int, metavar="K",
                        help="new participants per replication (default: the protocol's count)")
    parser.add_argument("--seed", type=int, metavar="S",
                        help="master seed: replication r runs from replicate_seed(seed, r) "
                             "(default: the protocol's seed)")
    parser.add_argument("--workers", type=positive_int, default=2, metavar="N",
                        help="worker processes (default: %(default)s)")
    parser.add_argument("--set", action="append", metavar="FIELD=VALUE",
                        help="override a protocol field, e.g. --set stimulus.f2_n=0.5 "
                             "(repeatable; default: none)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output directory (required; created if missing)")


def run(args: argparse.Namespace) -> int:
    from psychoclick.experiment.protocol import load_study, parse_overrides
    from psychoclick.progress import progress_bar
    from psychoclick.simulate.replicate import replicate

    study, reference = load_study(args.protocol, seed=args.seed,
                                  overrides=parse_overrides(args.set))
    if study.adaptive is not None:
        return _run_adaptive(args, study)
    with progress_bar("replications", total=args.replicates) as advance:
        result = replicate(study, args.replicates, study.seed, participants=args.participants,
                           workers=args.workers, progress=advance, reference=reference)
    csv, js = result.write(args.out)
    _print_replications(result.summary)
    print(f"wrote {csv} and {js}")
    return 0


def _run_adaptive(args: argparse.Namespace, study) -> int:
    """An adaptive protocol: predicted thresholds and trial counts (adaptive_replicate)."""
    import json
    from pathlib import Path

    from rich.console import Console
    from rich.table import Table

    from psychoclick.progress import progress_bar
    from psychoclick.simulate.adaptive_replicate import predict

    with progress_bar("replications", total=args.replicates) as advance:
        pred = predict(study, args.replicates, study.seed,
                       participants_per_replicate=args.participants,
                       workers=args.workers, progress=advance)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pred.table.to_csv(out / "thresholds.csv", index=False)
    (out / "summary.json").write_text(json.dumps(
        {"study": study.name, "replicates": args.replicates, "seed": study.seed,
         "parameter": study.adaptive.parameter, "procedures": pred.summary}, indent=2) + "\n")
    t = Table(title=f"{study.name}: predicted {study.adaptive.parameter} thresholds "
                    f"({args.replicates} replications)")
    for col in ("procedure", "P", "estimate (q05 q50 q95)", "true q50", "trials q50"):
        t.add_column(col, justify="right")
    nan = float("nan")
    for name, q in pred.summary.items():
        th, tr, nt = q["threshold"], q["true_threshold"], q["n_trials"]
        t.add_row(name, f"{q['target_p']:.3f}",
                  f"{th.get('q05', nan):.3g} {th.get('q50', nan):.3g} {th.get('q95', nan):.3g}",
                  f"{tr.get('q50', nan):.3g}", f"{nt.get('q50', nan):.0f}")
    Console().print(t)
    print(f"wrote {out / 'thresholds.csv'} and {out / 'summary.json'}")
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
