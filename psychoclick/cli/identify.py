"""``psychoclick identify``: sweep each mode of the simulated plate alone (open loop, stepped
sine), fit the circle of eq. 11 and write DIR/identified.yaml (the plate file
``psychoclick control --plate`` tunes from), DIR/identification.json and a Fig. 5 PNG per
mode. An unreliable result writes identified.UNRELIABLE.yaml instead and exits with status 1.
The work is :mod:`psychoclick.physics.identification`; this module only parses and prints.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from psychoclick.errors import IdentificationError

if TYPE_CHECKING:
    from psychoclick.physics.identification import IdentificationSettings

HELP = "system identification by frequency sweep and circle fits (paper Fig. 5); writes a plate file"
EXAMPLES = """examples:
  psychoclick identify --out out/id
  psychoclick identify --plate my_plate.yaml --noise-m-s 0.02 --out out/id
"""

# Written out rather than imported, so that building the parser does not import numpy:
# tests/physics/identification/test_cli.py checks each against its definition in
# psychoclick.physics.identification (sweeps.DEFAULT_*, loop.FIDELITIES).
DEFAULT_FROM_HZ = 34_000.0
DEFAULT_TO_HZ = 34_480.0
DEFAULT_VOLTAGE_V = 60.0
DEFAULT_NOISE_M_S = 0.01
FIDELITIES = ("averaged", "carrier")
#: the drive's limit (psychoclick.physics.controller.VOLTAGE_LIMIT_V): a clipped sweep
#: would bias the gain
VOLTAGE_LIMIT_V = 150.0
#: a noise above 1 m/s buries the resonance (the paper plate's circles have radii of 1-3 m/s
#: at 60 V): nothing can be identified
MAX_NOISE_M_S = 1.0
#: sweep frequencies: the ultrasonic band of plates like the paper's (34 kHz) with room on
#: both sides; the 10 kHz control loop demodulates any carrier, the sweep needs a resonance
MIN_HZ, MAX_HZ = 1_000.0, 200_000.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # here, not at the top: importing this module loads psychoclick.errors alone
    # (tests/physics/identification/test_cli.py)
    from psychoclick.cli.arguments import float_in, seed

    frequency_hz = float_in(MIN_HZ, MAX_HZ, name="frequency")
    parser.add_argument("--out", required=True,
                        help="output directory (required; created if missing; must not be a "
                             "file) for identified.yaml, identification.json and the figures; "
                             "an unreliable result writes identified.UNRELIABLE.yaml and exits 1")
    parser.add_argument("--plate",
                        help="plate file (YAML) of the simulated plate measured "
                             "(default: the paper's plate)")
    parser.add_argument("--noise-m-s", type=float_in(0.0, MAX_NOISE_M_S, name="noise"),
                        default=DEFAULT_NOISE_M_S,
                        help=f"Gaussian noise per measured component, m/s, in "
                             f"[0, {MAX_NOISE_M_S:g}] (default {DEFAULT_NOISE_M_S:g})")
    parser.add_argument("--seed", type=seed, default=0,
                        help="seed of the noise, an integer in [0, 2**63) (default 0)")
    parser.add_argument("--fidelity", choices=FIDELITIES, default="averaged",
                        help="plate model simulated, one of %(choices)s (default averaged)")
    parser.add_argument("--from-hz", type=frequency_hz, default=None,
                        help=f"lowest frequency, Hz, in [{MIN_HZ:.0f}, {MAX_HZ:.0f}] (default "
                             f"{DEFAULT_FROM_HZ:.0f}, widened as needed; a given range is not "
                             f"widened)")
    parser.add_argument("--to-hz", type=frequency_hz, default=None,
                        help=f"highest frequency, Hz, in [{MIN_HZ:.0f}, {MAX_HZ:.0f}] (default "
                             f"{DEFAULT_TO_HZ:.0f}, widened as needed; a given range is not "
                             f"widened)")
    parser.add_argument("--voltage-v",
                        type=float_in(0.0, VOLTAGE_LIMIT_V, low_open=True, name="voltage"),
                        default=DEFAULT_VOLTAGE_V,
                        help=f"drive amplitude V_d, V, in (0, {VOLTAGE_LIMIT_V:g}] (default "
                             f"{DEFAULT_VOLTAGE_V:g})")


def settings_from_args(args: argparse.Namespace) -> IdentificationSettings:
    """The :class:`~psychoclick.physics.identification.IdentificationSettings` of the command
    line; a user-given range is measured as given (no widening)."""
    from psychoclick.physics.identification import IdentificationSettings, SweepSettings

    user_range = args.from_hz is not None or args.to_hz is not None
    sw = SweepSettings(
        from_hz=DEFAULT_FROM_HZ if args.from_hz is None else args.from_hz,
        to_hz=DEFAULT_TO_HZ if args.to_hz is None else args.to_hz,
        voltage_v=args.voltage_v, noise_m_s=args.noise_m_s, fidelity=args.fidelity)
    if user_range:
        return IdentificationSettings(sweep=sw, max_extension_hz=0.0)
    return IdentificationSettings(sweep=sw)


def run(args: argparse.Namespace) -> int:
    """Sweep the simulated plate, fit, write the files of ``args.out``, print the estimates.

    Raises IdentificationError (exit status 1 through the CLI) after writing
    identification.json when the result is unreliable.
    """
    from psychoclick.outputs import output_files
    from psychoclick.physics.identification import (
        JSON_FILE,
        MODE_NAMES,
        PLATE_FILE,
        UNRELIABLE_PLATE_FILE,
        SimulatedInstrument,
        figure_file,
        identify,
        write_outputs,
    )
    from psychoclick.physics.plate import PlateParameters, load_plate

    # write_outputs writes (or removes) these names in --out: the directory and each name
    # are checked before the sweep
    output_files(args.out, PLATE_FILE, UNRELIABLE_PLATE_FILE, JSON_FILE,
                 *(figure_file(name) for name in MODE_NAMES))
    true_plate = load_plate(args.plate) if args.plate else PlateParameters()
    settings = settings_from_args(args)
    result = identify(SimulatedInstrument(true_plate), settings, seed=args.seed)
    paths = write_outputs(result, args.out, measured_plate=args.plate or "paper default")
    for m in result.modes:
        print(f"{m.name:>12}: f0 = {m.resonance_hz:.1f} +- {m.resonance_std_hz:.2f} Hz, "
              f"D/M = {m.bandwidth_rad_s:.1f} +- {m.bandwidth_std_rad_s:.2f} rad/s, "
              f"N/D = {m.gain_m_s_per_v:.5f} +- {m.gain_std_m_s_per_v:.5f} m/s/V"
              + ("" if m.reliable else "  UNRELIABLE"))
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
    if not result.reliable:
        raise IdentificationError(
            "identification unreliable, no identified.yaml written: " + "; ".join(result.reasons),
            result.reasons)
    return 0
