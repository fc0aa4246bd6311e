"""``psychoclick press``: simulate one press and write its trace, events and figure."""

from __future__ import annotations

import argparse
from pathlib import Path

from psychoclick.cli.arguments import float_in, seed

HELP = "simulate one press on the device: trace, events and figure"
EXAMPLES = """examples:
  psychoclick press --condition C1 --out out/press
  psychoclick press --condition C2 --f1-n 0.5 --u-m-s 0.2 --peak-force-n 1.5 --seed 4 --out out/press_c2
"""

#: the paper's conditions (psychoclick.device.trial_spec.PAPER_CONDITIONS; tests/cli checks)
CONDITIONS = ("C0", "C1", "C2")
#: forces the force sensor measures: a 10 N load cell (psychoclick.device.press_model)
MAX_FORCE_N = 10.0
#: set-points the 150 V drive can reach on the paper's plate without a finger are 2.3 m/s
#: (bending) and 3.1 m/s (longitudinal) at 34.2 kHz; above 2 m/s the press only saturates
MAX_U_M_S = 2.0

#: the controllers of psychoclick.device.trial_spec.CONTROLLERS (tests/cli checks), without
#: importing it: --help stays quick
CONTROLLER_HELP = {
    "paper": "the paper's PI as published (no decoupling, no load compensation)",
    "psychoclick": "the PI with psychoclick's d/q decoupling and finger-load compensation",
}

force_n = float_in(0.0, MAX_FORCE_N, low_open=True, name="force")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--condition", choices=CONDITIONS, default="C1",
                        help="the paper's condition (default: %(default)s)")
    parser.add_argument("--f1-n", type=force_n, default=0.4, metavar="N",
                        help=f"switch-on threshold f1, N, in (0, {MAX_FORCE_N:g}] and above the "
                             f"0.2 N release (default: %(default)s)")
    parser.add_argument("--f2-n", type=force_n, default=None, metavar="N",
                        help=f"inversion threshold f2, N, in (f1, {MAX_FORCE_N:g}] "
                             f"(default: f1 + 0.3 N)")
    parser.add_argument("--u-m-s", type=float_in(0.0, MAX_U_M_S, name="set-point"), default=0.3,
                        metavar="M_S",
                        help=f"U_B = U_L set-point amplitude, m/s, in [0, {MAX_U_M_S:g}] "
                             f"(default: %(default)s)")
    parser.add_argument("--controller", choices=tuple(CONTROLLER_HELP), default="paper",
                        help="the (d,q) controller: " + "; ".join(
                            f"{k}: {v}" for k, v in CONTROLLER_HELP.items())
                        + " (default: %(default)s, the controller of the paper's study)")
    parser.add_argument("--peak-force-n", type=force_n, default=None, metavar="N",
                        help=f"peak normal force of the press, N, in (0, {MAX_FORCE_N:g}] "
                             f"(default: drawn for a typical participant)")
    parser.add_argument("--seed", type=seed, default=0, metavar="S",
                        help="seed of the press and the sensor noise, an integer in [0, 2**63) "
                             "(default: %(default)s)")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR",
                        help="output directory (required; created if missing; must not be a "
                             "file)")


def run(args: argparse.Namespace) -> int:
    import json

    from psychoclick.api import press
    from psychoclick.device.figures import events_dict, plot_press
    from psychoclick.outputs import make_out_dir, output_files
    from psychoclick.record.format import VELOCITY_COLUMNS, VOLTAGE_COLUMNS

    # a bad --out, or a file in it that leads out of it, fails before the simulation; the
    # inputs are checked before anything is created (the spec and the press validate
    # themselves)
    out = Path(args.out)
    trace, events, figure = output_files(out, "trace.csv", "events.json", "press.png")
    one = press(condition=args.condition, f1_n=args.f1_n, f2_n=args.f2_n, u_m_s=args.u_m_s,
                controller=args.controller, peak_force_n=args.peak_force_n, seed=args.seed)
    r = one.result
    make_out_dir(out)
    # a session's trace columns without the session keys and the set-points (the figure
    # shows those)
    columns = ["t_s", "force_n", "state", *VELOCITY_COLUMNS, *VOLTAGE_COLUMNS,
               "friction_coefficient", "lateral_force_n"]
    r.to_pandas()[columns].to_csv(trace, index=False)
    events.write_text(json.dumps(events_dict(r), indent=2) + "\n")
    plot_press(r, figure, one.tactile)
    ev = r.events
    fmt = lambda x: "-" if x is None else f"{x * 1e3:.1f} ms"  # noqa: E731
    print(f"{args.condition} ({args.controller} controller): f1 at {fmt(ev.t_f1_s)}, f2 at {fmt(ev.t_f2_s)}, release at "
          f"{fmt(ev.t_release_s)}; tangential change at f1 {r.features.onset_step_n * 1e3:.1f} mN, "
          f"at f2 {r.features.lateral_step_n * 1e3:.1f} mN"
          f"{'; flags: ' + ', '.join(ev.flags) if ev.flags else ''}")
    print(f"wrote {trace}, {events}, {figure}")
    return 0
