"""``psychoclick device``: talk to a device over the wire protocol (``info``: its hello)."""

from __future__ import annotations

import argparse

from psychoclick.cli.arguments import positive_float

HELP = "ask a device (hardware or psychoclick emulate) who it is: its hello"
EXAMPLES = """examples:
  psychoclick device info socket://127.0.0.1:40123
  psychoclick device info serial:///dev/ttyACM0 --timeout 2
"""

ACTIONS = ("info",)
CAPABILITIES = ("simulation", "live_setpoint", "open_loop", "setpoint_channel")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=ACTIONS, metavar="ACTION",
                        help="what to do: info (print the device's hello)")
    parser.add_argument("url", metavar="URL",
                        help="the device: serial:///dev/ttyACM0, socket://127.0.0.1:PORT")
    parser.add_argument("--timeout", type=positive_float, default=2.0, metavar="S",
                        help="seconds to wait for the answer (default: %(default)s)")


def run(args: argparse.Namespace) -> int:
    from psychoclick.device.serial_backend import SerialDevice

    with SerialDevice(url=args.url, timeout_s=args.timeout) as dev:
        h = dev.hello
    caps = [name for bit, name in enumerate(CAPABILITIES) if h.capabilities & (1 << bit)]
    print(f"url: {args.url}")
    print(f"protocol: {h.major}.{h.minor}")
    print(f"firmware: {h.firmware_id}")
    print(f"sample rate: {h.sample_rate_hz} Hz")
    print(f"max frame: {h.max_frame_bytes} bytes")
    print(f"capabilities: {', '.join(caps) or 'none'}")
    if h.plate is None:
        print("plate: not stored")
    else:
        for i, mode in enumerate(("bending", "longitudinal")):
            res, bw, gain, mass = h.plate[4 * i:4 * i + 4]
            print(f"plate {mode}: resonance {res:g} Hz, bandwidth {bw:g} rad/s, "
                  f"gain {gain:g} m/s/V, modal mass {mass:g} kg")
    return 0
