"""``psychoclick emulate`` and ``psychoclick device``: real-time pacing (issue 14, item 6), the
pseudo-terminal as a serial port, decimated streams, the command lines."""

from __future__ import annotations

import math
import time

import numpy as np
from support import HANG_S

from psychoclick.cli import main as cli
from psychoclick.device import wire
from psychoclick.device.press_model import PressProfile
from psychoclick.device.serial_backend import SerialDevice
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import C1, TrialSpec

PRESS = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)
SPEC = TrialSpec(condition=C1)
T = 1e-4


def test_realtime_holds_10_khz(emulators):
    """--speed realtime paces the stream by the clock: a frame never leaves before its last
    sample's time, so the trial takes at least its duration, on any machine under any load.
    How little it lags behind the clock (each period's work, how late frames leave) is the
    load's as much as the emulator's on a shared 2-core machine: benchmarks/wire.py
    measures it (issue 27 item 7), and the link's stall limit is the hang guard here."""
    emu = emulators("--speed", "realtime")
    # first, so that the host's kernels are loaded before the clock starts
    expected = SimulatedDevice().run_trial(SPEC, PRESS, seed=2)
    with SerialDevice(url=emu.url, timeout_s=HANG_S) as dev:
        t0 = time.monotonic()
        r = dev.run_trial(SPEC, PRESS, seed=2)
        wall_s = time.monotonic() - t0
        s = dev.last_summary
    stream_s = r.force_n.size * T  # 1.36 s of press
    # never ahead of the clock (a frame leaves after its last sample)
    assert wall_s >= stream_s - 25 * T, (wall_s, stream_s)
    assert s.end_reason == wire.END_PRESS_OVER and s.n_samples == r.force_n.size
    assert r.events == expected.events


def test_a_pty_is_the_devices_serial_port(emulators, capsys):
    emu = emulators("--speed", "max", pty=True)
    assert emu.url.startswith("serial:///dev/")
    with SerialDevice(url=f"{emu.url}?baudrate=115200") as dev:  # accepted, and ignored
        got = dev.run_trial(SPEC, PRESS, seed=4)
    assert got.events == SimulatedDevice().run_trial(SPEC, PRESS, seed=4).events
    # the emulator keeps its end of the pty open: the port can be opened again
    assert cli.main(["device", "info", emu.url]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[:3] == [f"url: {emu.url}", "protocol: 1.0", "firmware: psychoclick-emulator (max)"]
    assert "capabilities: simulation, live_setpoint, open_loop, setpoint_channel" in out
    assert any(line.startswith("plate bending: resonance 34100 Hz") for line in out)


def test_a_decimated_stream_keeps_exact_event_times(max_emulator):
    expected = SimulatedDevice().run_trial(SPEC, PRESS, seed=5)
    with SerialDevice(url=max_emulator.url, decimation=5) as dev:
        got = dev.run_trial(SPEC, PRESS, seed=5)
    n = expected.force_n.size
    assert got.sample_period_s == 5 * T and got.force_n.size == math.ceil(n / 5)
    assert got.events == expected.events
    assert np.array_equal(got.u_m_s, expected.u_m_s[::5].astype(np.float32).astype(float))
    assert np.array_equal(got.setpoints_m_s, expected.setpoints_m_s[::5])


def test_emulate_usage_errors(capsys):
    assert cli.main(["emulate", "--tcp", "127.0.0.1:70000"]) == 2
    assert "PORT in [0, 65535]" in capsys.readouterr().err
    assert cli.main(["emulate"]) == 2  # --tcp or --pty is required
    assert cli.main(["emulate", "--tcp", "0", "--fault", "explode=1"]) == 1
    assert "'--fault' must be KEY=N" in capsys.readouterr().err


def test_the_plate_file_is_the_devices_plate(emulators, tmp_path, capsys):
    from dataclasses import replace

    from psychoclick.physics.plate import PlateParameters, load_plate, save_plate

    paper = PlateParameters()
    plate = replace(paper, bending=replace(paper.bending, resonance_hz=34_120.0))
    path = save_plate(plate, tmp_path / "plate.yaml")
    emu = emulators("--speed", "max", "--plate", str(path))
    assert cli.main(["device", "info", emu.url]) == 0
    assert "plate bending: resonance 34120 Hz" in capsys.readouterr().out
    stored = load_plate(path)
    with SerialDevice(url=emu.url, plate=stored) as dev:
        got = dev.run_trial(SPEC, PRESS, seed=6)
    expected = SimulatedDevice(plate=stored).run_trial(SPEC, PRESS, seed=6)
    assert np.array_equal(got.u_m_s, expected.u_m_s.astype(np.float32).astype(float))
