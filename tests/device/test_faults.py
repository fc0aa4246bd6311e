"""Faults of the link (issue 14, item 5): each ends in a DeviceError of one line that names
the device and says what happened. The emulator injects them (``--fault``, test only: here
its server runs in a thread, conftest.thread_emulator), or its process is killed mid-trial,
or it speaks another protocol version (a process, through ``psychoclick device info``)."""

from __future__ import annotations

import time

import pytest
from device.emulation import killed_while_streaming, thread_emulator
from support import HANG_S

from psychoclick.cli import main as cli
from psychoclick.device.press_model import PressProfile
from psychoclick.device.serial_backend import SerialDevice
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import C1, TrialSpec
from psychoclick.errors import DeviceError

PRESS = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)
SPEC = TrialSpec(condition=C1)
#: frames 1-4 are the hello and three acks: frame 61 is a SAMPLES frame mid-trial
AFTER = 60


def _one_line_error(url: str, run, match: str) -> str:
    with pytest.raises(DeviceError, match=match) as exc:
        run()
    text = str(exc.value)
    assert "\n" not in text and text.startswith(url), text
    return text


def test_emulator_killed_mid_trial(emulators):
    emu = emulators("--speed", "realtime")
    dev = SerialDevice(url=emu.url)
    with killed_while_streaming(dev, emu.kill) as killed:
        text = _one_line_error(emu.url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                               r"trial 1: the device closed the connection .*\(after \d+ sample")
    assert killed.is_set(), text
    # the next trial tries to reconnect, and says so
    _one_line_error(emu.url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                    r"cannot open \(.*refused\) \(reconnecting for trial 2\)")


def test_socket_closed_by_the_device():
    with thread_emulator(close_after=AFTER) as url:
        dev = SerialDevice(url=url)
        _one_line_error(url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                        r"trial 1: the device closed the connection")
        dev.close()


def test_corrupted_bytes_fail_the_crc_and_the_next_trial_recovers():
    with thread_emulator(corrupt_after=AFTER) as url:
        dev = SerialDevice(url=url)
        _one_line_error(url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                        r"trial 1: CRC mismatch in a \d+-byte frame \(corrupted bytes on the "
                        r"link\)")
        # a fresh connection and HELLO: the trial runs as in the simulation
        got = dev.run_trial(SPEC, PRESS, seed=1)
        assert got.events == SimulatedDevice().run_trial(SPEC, PRESS, seed=1).events
        dev.close()


def test_dropped_frame_is_a_sequence_gap():
    with thread_emulator(drop_after=AFTER) as url:
        dev = SerialDevice(url=url)
        _one_line_error(url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                        rf"trial 1: sequence gap: expected frame {AFTER}, got {AFTER + 1} "
                        rf"\(1 frame\(s\) lost\)")
        dev.close()


def test_stalled_device_times_out():
    with thread_emulator(stall_after=AFTER) as url:
        dev = SerialDevice(url=url, timeout_s=0.3)
        t0 = time.monotonic()
        _one_line_error(url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                        r"trial 1: the device stalled: no frame for 0.3 s")
        assert time.monotonic() - t0 < HANG_S  # a hang guard; the stall is the 0.3 s
        dev.close()


def test_protocol_versions_differ(emulators, capsys):
    url = emulators("--speed", "max", "--fault", "version=99").url
    _one_line_error(url, lambda: SerialDevice(url=url),
                    r"protocol version mismatch: the host speaks 1\.0, the device 99\.0")
    assert cli.main(["device", "info", url]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"psychoclick device: error: {url}: protocol "
                                                   f"version mismatch")
