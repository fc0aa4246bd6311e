"""``psychoclick calibrate``: fit the participant population to a target table, or check it."""

from __future__ import annotations

import argparse
from pathlib import Path

from psychoclick.cli.arguments import (
    MAX_REPLICATES,
    MAX_WORKERS,
    executor,
    executor_help,
    replicates,
    seed,
    workers,
)

HELP = "fit (or --check) the participant population on Table 1"
EXAMPLES = """examples:
  psychoclick calibrate --check --replicates 500 --out out/check
  psychoclick calibrate --target my_table.yaml --replicates 200 --seed 1 --out out/calibration
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--protocol", type=Path, metavar="PROTOCOL.yaml",
                        help="the study to simulate: its conditions (hence its controller), "
                             "design, participant count, plate and finger; --check uses its "
                             "population (default: the paper's study as published, "
                             "protocols/paper.yaml: the paper's PI, 10 participants x 10 x "
                             "C0/C1/C2)")
    parser.add_argument("--target", metavar="TABLE.yaml",
                        help="YAML target table (default: the paper's Table 1)")
    parser.add_argument("--replicates", type=replicates, default=200, metavar="N",
                        help=f"simulated replications of the study per bank, 1 to "
                             f"{MAX_REPLICATES} (default: %(default)s)")
    parser.add_argument("--seed", type=seed, default=0, metavar="S",
                        help="seed of the simulated replications, an integer in [0, 2**63); a "
                             "fit is judged on fresh ones from seed + 1 (default: %(default)s)")
    parser.add_argument("--workers", type=workers, metavar="N",
                        help=f"processes simulating the replications, 1 to {MAX_WORKERS}: a "
                             f"synonym of --executor local:N (default: 2)")
    parser.add_argument("--executor", type=executor, metavar="SPEC", help=executor_help("local:2, or local:N with --workers N"))
    parser.add_argument("--check", action="store_true",
                        help="do not fit: simulate the population (the protocol's, default "
                             "the paper's calibration) and compare (default: fit)")
    parser.add_argument("--sensitivity", action="store_true",
                        help="do not fit: scale each estimate of the model by x0.5 and x1.5 "
                             "(population held) and write how the predicted Table 1 moves, "
                             "on common random numbers (sensitivity.json, sensitivity.png; "
                             "docs/model.md) (default: fit)")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR",
                        help="output directory (required; created if missing; must not be a "
                             "file)")


def _bank(study, n, seed, label, executor):
    from psychoclick.progress import progress_bar
    from psychoclick.simulate.calibration import build_bank

    with progress_bar(label, total=n) as advance:
        return build_bank(study, n, seed, progress=advance, executor=executor)


def _study(path):
    """The study to simulate: the protocol's (its seed unused: replications have their own),
    else the paper's as published."""
    from psychoclick.simulate.calibration import paper_study

    if path is None:
        return paper_study()
    from psychoclick.experiment.protocol import load_study

    study, _ = load_study(path)
    return study


def _controller(study) -> str:
    """The controller the study's conditions run, by name (psychoclick.device.trial_spec)."""
    from psychoclick.device.trial_spec import CONTROLLERS

    used = {s.controller for s in study.conditions.values()}
    names = [n for n, c in CONTROLLERS.items() if c in used]
    return (f"controller {names[0]!r}" if len(names) == len(used) == 1
            else "controllers: " + ", ".join(sorted(map(repr, used))))


def run(args: argparse.Namespace) -> int:
    import time
    from dataclasses import replace

    from psychoclick.outputs import check_out_dir, make_out_dir, output_files
    from psychoclick.participant.population import Population, save_population
    from psychoclick.simulate.calibration import (
        PAPER_TABLE,
        fit,
        load_target,
        loss,
        quantile_summary,
        replicate_stats,
        success_rates,
        write_json,
    )
    from psychoclick.simulate.executors import choose

    out = check_out_dir(args.out)
    base = _study(args.protocol)
    table = (load_target(args.target, tuple(base.conditions)) if args.target
             else {c: t for c, t in PAPER_TABLE.items() if c in base.conditions})
    # what the run writes is checked before the simulation, so before the first write
    if args.sensitivity:
        if args.check or args.target:
            from psychoclick.errors import ParameterError

            raise ParameterError("--sensitivity takes neither --check nor --target (it "
                                 "predicts Table 1 with the study's population)")
        return _sensitivity(args, base, out)
    files = output_files(out, "calibration.json", *(() if args.check else ("population.yaml",)))
    calibration_file = files[0]
    # a spec: each bank opens it (and a Dask one connects) for its own simulation
    spec = choose(args.executor, args.workers)
    t0 = time.perf_counter()
    protocol = {"protocol": str(args.protocol) if args.protocol else None}
    if args.check:
        pop = base.population
        bank = _bank(base, args.replicates, args.seed, "simulating replications", spec)
        summary = quantile_summary(replicate_stats(success_rates(bank, pop), bank.conditions), table)
        report = {"replicates": args.replicates, "seed": args.seed, **protocol, "targets": summary,
                  "population": pop.to_dict(), "elapsed_s": time.perf_counter() - t0}
        make_out_dir(out)
        write_json(calibration_file, report)
        _print_summary(summary)
        within = all(q["target"] is None or q["q05"] <= q["target"] <= q["q95"]
                     for c in summary.values() for q in c.values())
        print(f"every target within [q05, q95]: {'yes' if within else 'NO'}; "
              f"wrote {calibration_file}")
        return 0
    # the fit starts from the defaults; the press model is the study's (it is not fitted)
    start = replace(Population(), press=base.population.press)
    study = replace(base, population=start)
    fit_bank = _bank(study, args.replicates, args.seed, "simulating the fitting bank", spec)
    before = loss(fit_bank, start, table)
    pop, after = fit(fit_bank, start, table)
    # judge the fit on fresh replications, not the ones it was fitted on
    check_bank = _bank(replace(base, population=pop), args.replicates, args.seed + 1,
                       "checking on fresh replications", spec)
    summary = quantile_summary(replicate_stats(success_rates(check_bank, pop), check_bank.conditions), table)
    population_file = files[1]
    make_out_dir(out)
    save_population(pop, population_file, header=(
        f"psychoclick calibrate --replicates {args.replicates} --seed {args.seed}"
        f"{f' --protocol {args.protocol}' if args.protocol else ''}\n"
        f"simulated study: {base.name} ({_controller(base)})\n"
        f"fitted to {'the paper Table 1' if not args.target else args.target}; loss {before:.3g} -> {after:.3g}"))
    write_json(calibration_file, {
        "replicates": args.replicates, "seed": args.seed, **protocol,
        "method": "simulated moments, "
        "common random numbers, Nelder-Mead", "loss_start": before, "loss_fitted": after,
        "population": pop.to_dict(), "targets": summary, "elapsed_s": time.perf_counter() - t0})
    _print_summary(summary)
    print(f"wrote {population_file} and {calibration_file}")
    return 0


def _sensitivity(args, study, out) -> int:
    from psychoclick.outputs import make_out_dir, output_files
    from psychoclick.progress import progress_bar
    from psychoclick.simulate.calibration import write_json
    from psychoclick.simulate.executors import choose
    from psychoclick.simulate.sensitivity import (
        largest_effects,
        plot_sensitivity,
        replications_needed,
        sensitivity,
    )

    report_file, figure = output_files(out, "sensitivity.json", "sensitivity.png")
    spec = choose(args.executor, args.workers)
    with progress_bar("simulating the variants", total=replications_needed(args.replicates)) as advance:
        report = sensitivity(study, args.replicates, args.seed, executor=spec, progress=advance)
    report["protocol"] = str(args.protocol) if args.protocol else None
    make_out_dir(out)
    write_json(report_file, report)
    plot_sensitivity(report, figure)
    base = report["baseline"]
    print("predicted Table 1 (mean over replications; success %): " + "; ".join(
        f"{c} median {t['median']:.1f}, mean {t['mean']:.1f}" for c, t in base.items()))
    print("largest effects on the predicted mean (points):")
    for name, factor, c, d in largest_effects(report, 8):
        print(f"  {name} x{factor:g}: {c} {d:+.1f}")
    print(f"wrote {report_file} and {figure}")
    return 0


def _print_summary(summary: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title="simulated replications vs target (success %)")
    for col in ("condition", "statistic", "target", "q05", "q50", "q95", "percentile"):
        t.add_column(col, justify="right")
    for c, stats in summary.items():
        for s, q in stats.items():
            if q["target"] is None:
                continue
            t.add_row(c, s, f"{q['target']:.2f}", f"{q['q05']:.2f}", f"{q['q50']:.2f}",
                      f"{q['q95']:.2f}", f"{q['percentile']:.0f}")
    Console().print(t)
