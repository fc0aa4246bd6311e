"""``psychoclick emulate``: a process that is the device, behind the wire protocol."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "be the device: the simulated plate behind the wire protocol, on TCP or a pty"
EXAMPLES = """examples:
  psychoclick emulate --tcp 127.0.0.1:0 --speed max
  psychoclick emulate --firmware qemu --tcp 127.0.0.1:0
"""

SPEEDS = ("realtime", "max")
FIRMWARES = ("host", "qemu")
DEFAULT_HOST = "127.0.0.1"


def address(text: str) -> tuple[str, int]:
    """``[HOST:]PORT``, HOST 127.0.0.1 unless given, PORT in [0, 65535] (0: any free port)."""
    host, _, port = text.rpartition(":")
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"must be [HOST:]PORT with PORT in [0, 65535] "
                                         f"(got {text!r})")
    return host or DEFAULT_HOST, int(port)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--tcp", type=address, metavar="HOST:PORT",
                       help="listen on TCP; HOST defaults to 127.0.0.1 (another address "
                            "exposes the device to that network: anyone who connects runs it); "
                            "PORT 0 picks a free one (default: off, one of --tcp/--pty is "
                            "required)")
    where.add_argument("--pty", action="store_true",
                       help="be a pseudo-terminal, as a USB serial port is (default: off)")
    parser.add_argument("--plate", type=Path, metavar="FILE", default=None,
                        help="the plate file (psychoclick identify) the device stores and "
                             "simulates (default: the paper's plate)")
    parser.add_argument("--speed", choices=SPEEDS, default=None,
                        help="realtime: one sample per 100 us; max: as fast as the host reads "
                             "(default: realtime; with --firmware qemu: max, its only speed)")
    parser.add_argument("--firmware", choices=FIRMWARES, default=None,
                        help="be the device with the reference firmware (firmware/, C) instead "
                             "of the Python emulator: host, its POSIX build; qemu, its STM32F405 "
                             "build on qemu-system-arm's netduinoplus2 (TCP only, as fast as "
                             "QEMU goes); built with make first if needed (default: the Python "
                             "emulator)")
    parser.add_argument("--fault", action="append", default=[], metavar="KEY=N",
                        help="test only: inject a fault (corrupt-after=N, drop-after=N, "
                             "stall-after=N, close-after=N frames; version=V); repeatable "
                             "(default: none)")


def run(args: argparse.Namespace) -> int:
    """Serves until interrupted. The first stdout line is the address it listens on."""
    from psychoclick.device.emulator import (
        EmulatorSettings,
        parse_faults,
        serve_pty,
        serve_tcp,
        warm_up,
    )
    from psychoclick.physics.plate import PlateParameters, load_plate

    plate = load_plate(args.plate) if args.plate else PlateParameters()
    if args.speed is None:
        args.speed = "max" if args.firmware == "qemu" else "realtime"
    if args.firmware:
        return _firmware(args, plate)
    settings = EmulatorSettings(plate=plate, speed=args.speed, faults=parse_faults(args.fault))
    warm_up(settings)

    def announce(line: str) -> None:
        print(line, flush=True)

    if args.pty:
        serve_pty(settings, announce)
    else:
        host, port = args.tcp
        if host != DEFAULT_HOST:
            print(f"psychoclick emulate: listening on {host} exposes the device to that "
                  f"network", file=sys.stderr)
        serve_tcp(host, port, settings, announce)
    return 0


def _firmware(args: argparse.Namespace, plate) -> int:
    """--firmware: the C firmware as the device (psychoclick.device.firmware)."""
    from psychoclick.device.firmware import serve
    from psychoclick.device.serial_backend import plate_tuple
    from psychoclick.errors import ParameterError

    if args.fault:
        raise ParameterError("'--fault' is the Python emulator's (test only): the firmware "
                             "injects no faults (got --firmware with --fault)")
    host, port = args.tcp if args.tcp else (DEFAULT_HOST, 0)
    if args.tcp and host != DEFAULT_HOST:
        print(f"psychoclick emulate: listening on {host} exposes the device to that network",
              file=sys.stderr)

    def announce(line: str) -> None:
        print(line, flush=True)

    return serve(args.firmware, host=host, port=port, pty=args.pty, speed=args.speed,
                 plate=plate_tuple(plate) if args.plate else None, announce=announce)
