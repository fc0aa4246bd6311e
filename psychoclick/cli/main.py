"""psychoclick: psychophysics experiments on a simulated ultrasonic haptic button.

The command line has one sub-command per job (argparse).

Every sub-command returns 0 on success, 1 on invalid input (with a one-line message naming
the file and the problem, never a traceback) and 2 on a usage error.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

from psychoclick.errors import PsychoclickError


def _cmd_control(args: argparse.Namespace) -> int:
    from psychoclick.physics.control_experiments import run_all
    from psychoclick.physics.figures import plot_dq_vectors, plot_experiment
    from psychoclick.physics.plate import PlateParameters, load_plate

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    true_plate = load_plate(args.true_plate) if args.true_plate else None
    tuned = load_plate(args.plate) if args.plate else PlateParameters()
    # --plate: the plate the controller is tuned from (e.g. identified.yaml);
    # --true-plate: the plate simulated (default: the same)
    plate = true_plate or tuned
    metrics, exps = run_all(plate, fidelity=args.fidelity, controller_plate=tuned)
    for exp in exps:
        plot_experiment(exp, out / f"{exp.name}.png")
    plot_dq_vectors(next(e for e in exps if e.name == "off_resonance_coupled"),
                    out / "dq_vectors.png")
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    _print_control_summary(metrics)
    print(f"wrote {len(exps) + 1} figures and {out / 'metrics.json'}")
    return 0


def _print_control_summary(metrics: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title="control experiments (5 % settling, slowest component)")
    for col in ("experiment", "settling ms", "overshoot %", "error %", "V peak", "V steady"):
        table.add_column(col, justify="right" if col != "experiment" else "left")
    for group, runs in metrics.items():
        if group == "fidelity":
            continue
        for name, m in runs.items():
            table.add_row(f"{group}/{name}", f"{m['settling_time_s'] * 1e3:.2f}",
                          f"{m['overshoot_pct']:.2f}", f"{m['steady_state_error_pct']:.3f}",
                          f"{m['peak_voltage_v']:.1f}", f"{m['steady_voltage_v']:.1f}")
    Console().print(table)
    f = metrics["fidelity"]
    print(f"averaged vs carrier (Fig. 9 run, after 0.5 ms): max error "
          f"{f['max_relative_error'] * 100:.2f} % of the set-point, steady "
          f"{f['steady_state_relative_error'] * 100:.4f} %")


def _add_control(sub) -> None:
    p = sub.add_parser("control", help="reproduce the paper's control experiments (Figs. 6-11)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--plate", help="plate file the controller is tuned from (default: paper's)")
    p.add_argument("--true-plate", help="plate file simulated (default: the --plate one)")
    p.add_argument("--fidelity", choices=("averaged", "carrier"), default="averaged")
    p.set_defaults(func=_cmd_control)


#: modules that register a sub-command with ``add_parser(subparsers)``; imported lazily
_MODULES = ["psychoclick.cli.press", "psychoclick.physics.identification", "psychoclick.cli.calibrate",
            "psychoclick.cli.run"]


def _adders() -> list[Callable]:
    import importlib

    from psychoclick.cli import run as run_cli
    adders = [_add_control]
    for name in _MODULES:
        try:
            adders.append(importlib.import_module(name).add_parser)
        except ModuleNotFoundError as exc:
            if exc.name != name:  # a missing dependency, not an optional module
                raise
    return adders + [_add_replicate, run_cli.add_replay, run_cli.add_report]


def _add_replicate(sub) -> None:
    from psychoclick.cli import replicate

    p = sub.add_parser("replicate", help=replicate.HELP, epilog=replicate.EXAMPLES,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    replicate.add_arguments(p)
    p.set_defaults(func=replicate.run)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="psychoclick", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version",
                        version=f"psychoclick {__import__('psychoclick').__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _adders():
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except PsychoclickError as exc:
        print(f"psychoclick {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"psychoclick {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
