"""A session runs through the wire protocol exactly as in process (issue 14; issue 27, item
5): the same trials.csv, every column as written (but wall_*, session, row_sha256), and the
same traces.parquet samples, over TCP and a pty;
a device that dies aborts the session with every finished trial kept, and --resume after
the device is back gives the files of an uninterrupted run."""

import json
import subprocess
import sys

import pandas as pd
import pytest
from device.emulation import EmulatorProcess
from support import HANG_S

from psychoclick.errors import DeviceError
from psychoclick.record.format import seed_columns
from psychoclick.session.runner import run_session
from psychoclick.session.verify import verify

SMALL = """name: wire
seed: 21
participants: {count: 2}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 2, order: random, practice: [C1]}
"""


@pytest.fixture(scope="module")
def protocol(tmp_path_factory):
    f = tmp_path_factory.mktemp("p") / "wire.yaml"
    f.write_text(SMALL)
    return f


@pytest.fixture(scope="module")
def reference(protocol, tmp_path_factory):
    return run_session(protocol, out=tmp_path_factory.mktemp("ref"),
                       progress=False).path


def _rows(session):
    df = pd.read_csv(session / "trials.csv", dtype=str, keep_default_na=False)
    return df[seed_columns(df.columns)]


def _same(session, reference):
    """Every column of trials.csv as written (but wall_*, session, the chain) and every
    trace sample equal: the features and P(yes) come from the float32 traces the wire
    delivers and traces.parquet holds, in process as through the wire."""
    pd.testing.assert_frame_equal(_rows(session), _rows(reference))
    ta, tb = pd.read_parquet(session / "traces.parquet"), pd.read_parquet(reference / "traces.parquet")
    pd.testing.assert_frame_equal(ta, tb, check_exact=True)


@pytest.mark.parametrize("pty", [False, True], ids=["tcp", "pty"])
def test_the_session_through_the_emulator_equals_in_process(protocol, reference, tmp_path, pty):
    emulator = EmulatorProcess("--speed", "max", pty=pty)
    try:
        r = subprocess.run([sys.executable, "-m", "psychoclick", "run", str(protocol), "--out",
                            str(tmp_path), "--no-rerun", "--device", emulator.url],
                           capture_output=True, text=True, timeout=HANG_S)
    finally:
        emulator.kill()
    assert r.returncode == 0, r.stderr
    (session,) = tmp_path.glob("wire-*")
    assert json.loads((session / "session.json").read_text())["device"] == emulator.url
    _same(session, reference)
    assert verify(session).ok


def test_a_dead_device_aborts_keeps_trials_and_resume_finishes(protocol, reference, tmp_path):
    emulator = EmulatorProcess("--speed", "max")
    seen = {"n": 0}

    def kill_after_five(i, n):
        seen["n"] += 1
        if seen["n"] == 5:
            emulator.kill()

    with pytest.raises(DeviceError) as exc:
        run_session(protocol, out=tmp_path, progress=False, on_trial=kill_after_five,
                    device_url=emulator.url)
    assert "session aborted" in str(exc.value) and "\n" not in str(exc.value)
    (session,) = tmp_path.glob("wire-*")
    assert json.loads((session / "session.json").read_text())["status"] == "aborted"
    kept = len(_rows(session))
    assert kept >= 5
    again = EmulatorProcess("--speed", "max")
    try:
        s = run_session(None, resume=session, progress=False, device_url=again.url)
    finally:
        again.kill()
    assert s.status == "complete"
    _same(session, reference)


@pytest.mark.parametrize("fault", ["nan force", "flags contradict the events",
                                   "force offset by -5 N after f1"])
def test_a_device_that_breaks_a_rule_aborts_keeps_trials_and_resume_reruns(
        protocol, reference, tmp_path, fault):
    """Issue 23, item 6: the trial that fails a check is not recorded, every finished one
    is, and the resume runs it again (here on a device that behaves)."""
    from device.fake_device import FakeDevice
    from device.test_untrusted_device import CASES

    with FakeDevice(faults={4: CASES[fault][0]}) as bad:
        with pytest.raises(DeviceError) as exc:
            run_session(protocol, out=tmp_path, progress=False,
                        device_url=bad.url)
    text = str(exc.value)
    assert "\n" not in text and f"{bad.url}: trial 4: " in text
    assert "session aborted with every finished trial kept. Resume with" in text
    (session,) = tmp_path.glob("wire-*")
    assert json.loads((session / "session.json").read_text())["status"] == "aborted"
    assert len(_rows(session)) == 3 and "nan" not in (session / "trials.csv").read_text()
    with FakeDevice() as good:
        s = run_session(None, resume=session, progress=False, device_url=good.url)
    assert s.status == "complete"
    _same(session, reference)
    assert verify(session).ok
