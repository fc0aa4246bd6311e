"""``psychoclick control``: the paper's control experiments (Figs. 6-11), their figures and
``metrics.json``; Figs. 9 and 11 under the paper's PI and psychoclick's controller
(``CONTROLLERS`` of :mod:`psychoclick.device.trial_spec`), side by side."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HELP = "reproduce the paper's control experiments (Figs. 6-11)"
EXAMPLES = """examples:
  psychoclick control --out out/control
  psychoclick control --plate out/id/identified.yaml --true-plate my_plate.yaml --out out/control
"""

FIDELITIES = ("averaged", "carrier")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, type=Path, metavar="DIR",
                        help="output directory (required; created if missing; must not be a "
                             "file)")
    parser.add_argument("--plate", metavar="FILE",
                        help="plate file the controller is tuned from, e.g. identified.yaml "
                             "(default: the paper's plate)")
    parser.add_argument("--true-plate", metavar="FILE",
                        help="plate file simulated (default: the --plate one)")
    parser.add_argument("--fidelity", choices=FIDELITIES, default="averaged",
                        help="plate model: the averaged (d,q) envelopes or the carrier itself "
                             "(default: %(default)s)")


def run(args: argparse.Namespace) -> int:
    from psychoclick.device.trial_spec import CONTROLLERS
    from psychoclick.outputs import make_out_dir, output_files
    from psychoclick.physics.control_experiments import PAPER, run_all
    from psychoclick.physics.figures import figure_plan, plot_dq_vectors, plot_plan
    from psychoclick.physics.plate import PlateParameters, load_plate

    out = Path(args.out)
    output_files(out, "dq_vectors.png", "metrics.json")  # fail before the 10 s of simulation
    true_plate = load_plate(args.true_plate) if args.true_plate else None
    tuned = load_plate(args.plate) if args.plate else PlateParameters()
    # --plate: the plate the controller is tuned from (e.g. identified.yaml);
    # --true-plate: the plate simulated (default: the same)
    plate = true_plate or tuned
    metrics, exps = run_all(plate, controllers=CONTROLLERS, fidelity=args.fidelity,
                            controller_plate=tuned)
    # every file is checked before the first is written (the figure names are the
    # experiments, known once they have run; Fig. 11's pair is one overlaid figure)
    plan = figure_plan(exps)
    *figures, dq_figure, metrics_file = output_files(
        out, *(f"{entry[0]}.png" for entry in plan), "dq_vectors.png", "metrics.json")
    make_out_dir(out)
    for entry, figure in zip(plan, figures, strict=True):
        plot_plan(entry, figure)
    plot_dq_vectors(next(e for e in exps if e.name == f"off_resonance_{PAPER}"), dq_figure)
    metrics_file.write_text(json.dumps(metrics, indent=2) + "\n")
    _print_summary(metrics)
    print(f"wrote {len(figures) + 1} figures and {metrics_file}")
    return 0


def _print_summary(metrics: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title="control experiments (5 % settling: slowest component, and each)")
    for col in ("experiment", "settling ms", "bd / bq / ld / lq ms", "overshoot %", "error %",
                "V peak", "V steady"):
        table.add_column(col, justify="right" if col != "experiment" else "left", no_wrap=True)
    for name, m in _runs(metrics):
        each = m["settling_time_by_component_s"]
        table.add_row(name, f"{m['settling_time_s'] * 1e3:.2f} ({m['slowest_component']})",
                      " / ".join(f"{each[c] * 1e3:.2f}" if c in each else "-"
                                 for c in ("bd", "bq", "ld", "lq")),
                      f"{m['overshoot_pct']:.2f}", f"{m['steady_state_error_pct']:.3f}",
                      f"{m['peak_voltage_v']:.1f}", f"{m['steady_voltage_v']:.1f}")
    Console(width=max(Console().width, 132)).print(table)
    f = metrics["fidelity"]
    print(f"averaged vs carrier (Fig. 9 run, after 0.5 ms): max error "
          f"{f['max_relative_error'] * 100:.2f} % of the set-point, steady "
          f"{f['steady_state_relative_error'] * 100:.4f} %")


def _runs(metrics: dict, prefix: str = ""):
    """(path, metrics) of every run in ``metrics.json``, e.g. ``reversal/paper/finger``."""
    for key, value in metrics.items():
        if key in ("fidelity", "controllers") and not prefix:
            continue
        if isinstance(value, dict) and "settling_time_s" in value:
            yield f"{prefix}{key}", value
        elif isinstance(value, dict):
            yield from _runs(value, f"{prefix}{key}/")
