"""``psychoclick press``: simulate one press and write its trace, events and figure."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "simulate one press on the device: trace, events and figure"
EXAMPLES = """examples:
  psychoclick press --condition C1 --out out/press
  psychoclick press --condition C2 --f1-n 0.5 --u-m-s 0.2 --peak-force-n 1.5 --seed 4 --out out/press_c2
"""

#: the paper's conditions (psychoclick.device.trial_spec.PAPER_CONDITIONS; tests/cli checks)
CONDITIONS = ("C0", "C1", "C2")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--condition", choices=CONDITIONS, default="C1",
                        help="the paper's condition (default: %(default)s)")
    parser.add_argument("--f1-n", type=float, default=0.4, metavar="N",
                        help="switch-on threshold f1, N (default: %(default)s)")
    parser.add_argument("--f2-n", type=float, default=None, metavar="N",
                        help="inversion threshold f2, N (default: f1 + 0.3 N)")
    parser.add_argument("--u-m-s", type=float, default=0.3, metavar="M_S",
                        help="U_B = U_L set-point amplitude, m/s (default: %(default)s)")
    parser.add_argument("--peak-force-n", type=float, default=None, metavar="N",
                        help="peak normal force of the press, N (default: drawn for a typical "
                             "participant)")
    parser.add_argument("--seed", type=int, default=0, metavar="N",
                        help="seed of the press and the sensor noise (default: %(default)s)")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR",
                        help="output directory (required; created if missing)")


def run(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from psychoclick.device.figures import events_dict, plot_press
    from psychoclick.device.press_model import PressModel
    from psychoclick.device.simulated import SimulatedDevice
    from psychoclick.device.trial_spec import PAPER_CONDITIONS, TrialSpec
    from psychoclick.session.format import VELOCITY_COLUMNS, VOLTAGE_COLUMNS

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    kw = {"condition": PAPER_CONDITIONS[args.condition], "f1_n": args.f1_n,
          "u_b_m_s": args.u_m_s, "u_l_m_s": args.u_m_s}
    if args.f2_n is not None:
        kw["f2_n"] = args.f2_n
    spec = TrialSpec(**kw)
    rng = np.random.default_rng(np.random.SeedSequence(args.seed))
    model = PressModel()
    typical = model.participant_typical(rng)
    press = model.press(typical, rng)
    if args.peak_force_n is not None:
        from dataclasses import replace

        press = replace(press, peak_force_n=args.peak_force_n)
    with SimulatedDevice() as dev:
        dev.reset(seed=args.seed)
        r = dev.run_trial(spec, press, seed=args.seed)
    # a session's trace columns without the session keys and the set-points (the figure
    # shows those)
    columns = ["t_s", "force_n", "state", *VELOCITY_COLUMNS, *VOLTAGE_COLUMNS,
               "friction_coefficient", "lateral_force_n"]
    r.to_pandas()[columns].to_csv(out / "trace.csv", index=False)
    (out / "events.json").write_text(json.dumps(events_dict(r), indent=2) + "\n")
    plot_press(r, out / "press.png")
    ev = r.events
    fmt = lambda x: "-" if x is None else f"{x * 1e3:.1f} ms"  # noqa: E731
    print(f"{args.condition}: f1 at {fmt(ev.t_f1_s)}, f2 at {fmt(ev.t_f2_s)}, release at "
          f"{fmt(ev.t_release_s)}; tangential step at f2 {r.features.lateral_step_n * 1e3:.1f} mN"
          f"{'; flags: ' + ', '.join(ev.flags) if ev.flags else ''}")
    print(f"wrote {out / 'trace.csv'}, {out / 'events.json'}, {out / 'press.png'}")
    return 0
