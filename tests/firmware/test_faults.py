"""The faults of docs/wire-protocol.md section 6 against the host firmware: each fails the
trial with the host's one-line DeviceError naming the device, the trial and the samples
received, the next trial reconnects, and a session that meets one keeps every finished
trial (and --resume completes it with the rows of an in-process run). The link's faults are
injected by a proxy (linkfaults.py), on either direction; the device's side of them (ERROR
crc, sequence_gap, version_mismatch) is checked on its answers."""

from __future__ import annotations

import json
from urllib.parse import urlsplit

import numpy as np
import pandas as pd
import pytest
from device.emulation import killed_while_streaming
from device.test_session_on_emulator import SMALL
from firmware.linkfaults import Faults, FaultyLink

from psychoclick.cli import main as cli
from psychoclick.device import wire
from psychoclick.device.press_model import PressProfile
from psychoclick.device.serial_backend import Link, SerialDevice, open_port
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import C1, TrialSpec
from psychoclick.errors import DeviceError
from psychoclick.session.runner import run_session

PRESS = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)
SPEC = TrialSpec(condition=C1)
#: device frames 1-4 are the hello and three acks: frame 61 is a SAMPLES frame mid-trial
AFTER = 60


def _target(url: str) -> tuple[str, int]:
    parts = urlsplit(url)
    return parts.hostname, parts.port


def _one_line_error(url: str, run, match: str) -> str:
    with pytest.raises(DeviceError, match=match) as exc:
        run()
    text = str(exc.value)
    assert "\n" not in text and text.startswith(url), text
    return text


def _recovers(dev) -> None:
    """The next trial opens a new connection and runs as in the simulation."""
    got = dev.run_trial(SPEC, PRESS, seed=1)
    assert got.events == SimulatedDevice().run_trial(SPEC, PRESS, seed=1).events


def test_a_corrupted_device_frame_fails_the_crc_and_the_next_trial_recovers(host_fw):
    with FaultyLink(target=_target(host_fw.url), faults=Faults(corrupt_after=AFTER)) as link:
        dev = SerialDevice(url=link.url)
        _one_line_error(link.url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                        r"trial 1: CRC mismatch in a \d+-byte frame \(corrupted bytes on the "
                        r"link\) \(after \d+ sample")
        _recovers(dev)
        dev.close()


def test_a_corrupted_host_frame_is_reported_by_the_device(host_fw):
    """The device discards it, answers ERROR crc and ends a streaming trial."""
    with FaultyLink(target=_target(host_fw.url), faults=Faults(corrupt_host_after=2)) as link:
        dev = SerialDevice(url=link.url)  # host frames: HELLO, CONFIGURE, SIM_TRIAL (44 + 8)
        _one_line_error(link.url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                        r"trial 1: the device reported crc: CRC mismatch in a 52-byte frame "
                        r"\(corrupted bytes on the link\) \(after 0 sample")
        _recovers(dev)
        dev.close()


def test_a_dropped_device_frame_is_a_sequence_gap(host_fw):
    with FaultyLink(target=_target(host_fw.url), faults=Faults(drop_after=AFTER)) as link:
        dev = SerialDevice(url=link.url)
        _one_line_error(link.url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                        rf"trial 1: sequence gap: expected frame {AFTER}, got {AFTER + 1} "
                        rf"\(1 frame\(s\) lost\)")
        _recovers(dev)
        dev.close()


def test_a_dropped_host_frame_is_a_gap_the_device_reports(host_fw):
    with FaultyLink(target=_target(host_fw.url), faults=Faults(drop_host_after=2)) as link:
        dev = SerialDevice(url=link.url)  # the SIM_TRIAL (seq 2) never arrives
        _one_line_error(link.url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                        r"trial 1: the device reported sequence_gap: expected frame 2, got 3")
        _recovers(dev)
        dev.close()


def test_a_stalled_link_times_out(host_fw):
    with FaultyLink(target=_target(host_fw.url), faults=Faults(stall_after=AFTER)) as link:
        dev = SerialDevice(url=link.url, timeout_s=0.3)
        _one_line_error(link.url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                        r"trial 1: the device stalled: no frame for 0.3 s")
        dev.close()


def test_a_closed_connection(host_fw):
    with FaultyLink(target=_target(host_fw.url), faults=Faults(close_after=AFTER)) as link:
        dev = SerialDevice(url=link.url)
        _one_line_error(link.url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                        r"trial 1: the device closed the connection")
        dev.close()


def test_the_firmware_killed_mid_trial(firmwares):
    fw = firmwares("host", speed="realtime", fresh=True)
    dev = SerialDevice(url=fw.url)
    with killed_while_streaming(dev, fw.kill) as killed:
        _one_line_error(fw.url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                        r"trial 1: the device closed the connection .*\(after \d+ sample")
    assert killed.is_set()
    _one_line_error(fw.url, lambda: dev.run_trial(SPEC, PRESS, seed=1),
                    r"cannot open \(.*refused\) \(reconnecting for trial 2\)")


def test_another_protocol_version_is_refused_both_ways(host_fw, capsys):
    # the host meets a device of another major version
    with FaultyLink(target=_target(host_fw.url), faults=Faults(version=99)) as link:
        _one_line_error(link.url, lambda: SerialDevice(url=link.url),
                        r"protocol version mismatch: the host speaks 1\.0, the device 99\.0")
        assert cli.main(["device", "info", link.url]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "protocol version mismatch" in err
    # the device meets a host of another major version: HELLO_INFO, then version_mismatch
    lk = Link(open_port(host_fw.url, timeout_s=5.0), timeout_s=5.0)
    try:
        lk.send(wire.Hello(major=2, minor=3))
        t, seq, payload = lk.receive_frame()
        assert t == wire.HELLO_INFO and seq == 0
        t, _, payload = lk.receive_frame()
        err = wire.Error.unpack(payload)
        assert (err.name, err.text) == ("version_mismatch", "the device speaks protocol 1")
        lk.send(wire.Ping(token=5))
        err = wire.Error.unpack(lk.receive_frame()[2])
        assert err.name == "version_mismatch"
    finally:
        lk.close()


def test_an_error_the_device_reports_fails_the_command(host_fw, monkeypatch):
    """ERROR received: the host's one line names the device's error and its text. The host
    checks its commands against the same ranges (psychoclick/device/ranges.py) and sends
    none out of them, so its check is switched off here for the firmware to answer."""
    from dataclasses import replace

    spec = replace(SPEC, f1_n=150.0, f2_n=160.0)  # above the firmware's 100 N
    dev = SerialDevice(url=host_fw.url)
    _one_line_error(host_fw.url, lambda: dev.run_trial(spec, PRESS, seed=1),
                    r"trial 1: the host will not send Configure: 'f1_n' must be in \(0, 100\] N "
                    r"\(got f1_n=150\.0\)")
    monkeypatch.setattr(SerialDevice, "_check_commands", lambda self, commands, plate: None)
    _one_line_error(host_fw.url, lambda: dev.run_trial(spec, PRESS, seed=1),
                    r"trial 2: the device reported bad_value: 'f1_n' must be in \(0, 100\] N "
                    r"\(got f1_n=150\.0\)")
    _recovers(dev)
    dev.close()


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    f = tmp_path_factory.mktemp("p") / "wire.yaml"
    f.write_text(SMALL)
    ref = run_session(f, out=tmp_path_factory.mktemp("ref"), progress=False).path
    return f, ref


def rows(session) -> pd.DataFrame:
    df = pd.read_csv(session / "trials.csv", keep_default_na=False)
    # the wall times, the session's name and the hash chain over them differ by nature
    return df.drop(columns=[c for c in df.columns if c.startswith("wall_")]
                   + ["session", "row_sha256"])


def same_rows(session, reference, *, rtol: float = 1e-5, atol: float = 1e-7) -> dict:
    """Every column but the floats identical; the floats within float32 rounding. Returns
    the largest absolute difference of each float column."""
    from psychoclick.record.format import TRIAL_COLUMNS

    a, b = rows(session), rows(reference)
    assert list(a.columns) == list(b.columns) and len(a) == len(b)
    kinds = {c.name: c.kind for c in TRIAL_COLUMNS}
    worst = {}
    for c in a.columns:
        if kinds.get(c) == "float":
            x, y = pd.to_numeric(a[c]), pd.to_numeric(b[c])
            assert (x.isna() == y.isna()).all(), c
            # a feature near 0 (a friction drop of 1e-6 where nothing changes) differs by
            # the traces' float32 loop (2e-6 of their scale), not by its own size
            scale = float(np.nanmax(np.abs(y))) if y.notna().any() else 0.0
            np.testing.assert_allclose(x, y, rtol=rtol, atol=max(atol, 1e-6 * scale),
                                       err_msg=c)
            d = np.abs(x - y).dropna()
            worst[c] = float(d.max()) if len(d) else 0.0
        else:
            assert (a[c].astype(str) == b[c].astype(str)).all(), c
    return worst


@pytest.mark.parametrize("fault", ["killed", "corrupted"])
def test_a_session_keeps_its_trials_and_resume_finishes(small, firmwares, tmp_path, fault):
    protocol, reference = small
    fw = firmwares("host", speed="max", fresh=True)
    seen = {"n": 0}
    link = FaultyLink(target=_target(fw.url),
                      faults=Faults(corrupt_after=1500 if fault == "corrupted" else None))

    def kill_after_five(i, n):
        seen["n"] += 1
        if seen["n"] == 5 and fault == "killed":
            fw.kill()

    with pytest.raises(DeviceError) as exc:
        run_session(protocol, out=tmp_path, progress=False,
                    on_trial=kill_after_five, device_url=link.url)
    text = str(exc.value)
    assert "session aborted" in text and "\n" not in text and link.url in text
    (session,) = tmp_path.glob("wire-*")
    assert json.loads((session / "session.json").read_text())["status"] == "aborted"
    kept = len(rows(session))
    assert kept >= 1
    link.close()
    again = firmwares("host", speed="max", fresh=True)
    s = run_session(None, resume=session, progress=False, device_url=again.url)
    assert s.status == "complete"
    same_rows(session, reference)
