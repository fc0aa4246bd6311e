"""A lab's own backend (issue 27, item 3): registered through the ``psychoclick.backends``
entry-point group as a package does it (a dist-info with entry_points.txt on the path), it
passes check_backend and runs a session, which equals the in-process one; a backend that
breaks the contract (written to the old Protocol, raising something else than DeviceError,
returning wrong results) fails in one DeviceError line, the session aborted and resumable;
and check_backend names what a broken backend breaks."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from device.lab_device import BenchRig, OldRig

from psychoclick.device import BackendCheckError, check_backend
from psychoclick.device.backends import open_backend
from psychoclick.errors import DeviceError
from psychoclick.record.format import seed_columns
from psychoclick.session.runner import run_session
from psychoclick.session.verify import verify

SMALL = """name: lab
seed: 21
participants: {count: 2}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 2, order: random, practice: [C1]}
"""
ENTRY_POINTS = {"bench": "lab_device:open_rig", "oldrig": "lab_device:open_old_rig"}


def register(site: Path) -> Path:
    """lab_device as an installed package would be: the module and a dist-info whose
    entry_points.txt declares its backends in the group psychoclick.backends."""
    site.mkdir(parents=True, exist_ok=True)
    shutil.copy(Path(__file__).with_name("lab_device.py"), site / "lab_device.py")
    info = site / "psychoclick_lab_bench-1.0.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: psychoclick-lab-bench\n"
                                   "Version: 1.0\n")
    (info / "entry_points.txt").write_text(
        "[psychoclick.backends]\n" + "".join(f"{k} = {v}\n" for k, v in ENTRY_POINTS.items()))
    return site


@pytest.fixture
def lab(tmp_path, monkeypatch):
    """The lab's package on sys.path (removed after the test)."""
    site = register(tmp_path / "site")
    monkeypatch.syspath_prepend(str(site))
    return site


@pytest.fixture(scope="module")
def protocol(tmp_path_factory):
    f = tmp_path_factory.mktemp("p") / "lab.yaml"
    f.write_text(SMALL)
    return f


@pytest.fixture(scope="module")
def reference(protocol, tmp_path_factory):
    return run_session(protocol, out=tmp_path_factory.mktemp("ref"), progress=False).path


def _rows(session: Path) -> pd.DataFrame:
    df = pd.read_csv(session / "trials.csv", dtype=str, keep_default_na=False)
    return df[seed_columns(df.columns)]


def _status(session: Path) -> str:
    return json.loads((session / "session.json").read_text())["status"]


def test_the_lab_backend_passes_check_backend():
    report = check_backend(BenchRig("bench://rig-1"))
    assert report.name == "bench" and report.reproducible and report.trials == 12
    assert report.checks == ("members", "reset", "run_trial", "run_batch", "reproducible",
                             "close", "context manager")


def test_a_session_on_a_backend_registered_as_an_entry_point(lab, protocol, reference,
                                                              tmp_path):
    from importlib.metadata import entry_points

    assert {ep.name for ep in entry_points(group="psychoclick.backends")} >= set(ENTRY_POINTS)
    with open_backend("bench://rig-1") as dev:
        assert type(dev).__module__ == "lab_device"  # the package's, through its entry point
        assert check_backend(dev).trials > 0
    s = run_session(protocol, out=tmp_path / "lib", progress=False, device_url="bench://rig-1")
    assert s.status == "complete" and verify(s.path).ok
    assert json.loads((s.path / "session.json").read_text())["device"] == "bench://rig-1"
    pd.testing.assert_frame_equal(_rows(s.path), _rows(reference))
    # and from the command line, the package found the same way (PYTHONPATH)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(lab), os.environ.get(
        "PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, "-m", "psychoclick", "run", str(protocol), "--out",
                        str(tmp_path / "cli"), "--no-rerun", "--device", "bench://rig-2"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    (cli,) = (tmp_path / "cli").glob("lab-*")
    pd.testing.assert_frame_equal(_rows(cli), _rows(reference))


@pytest.mark.parametrize("url, says, kept", [
    ("oldrig://bench", "gives a OldRig, which is not a DeviceBackend: it lacks reproducible, "
                       "sample_period_s, max_batch, run_batch", 0),
    ("bench://rig?fault=raise-after-3", "device backend 'bench' broke its contract: run_batch "
                                        "raised ValueError: the rig's ADC overflowed on trial 4", 3),
    ("bench://rig?fault=wrong-seed", "run_batch returned, for trial 1 of 1, a result of seed", 0),
])
def test_a_backend_that_breaks_the_contract_aborts_in_one_line_and_resumes(
        lab, protocol, reference, tmp_path, url, says, kept):
    with pytest.raises(DeviceError) as exc:
        run_session(protocol, out=tmp_path, progress=False, device_url=url)
    text = str(exc.value)
    assert says in text and "\n" not in text, text
    assert text.endswith("session aborted with every finished trial kept. Resume with: "
                         f"psychoclick run --resume {next(tmp_path.glob('lab-*'))}")
    (session,) = tmp_path.glob("lab-*")
    recorded = len(_rows(session)) if (session / "trials.csv").exists() else 0
    assert _status(session) == "aborted" and recorded == kept
    s = run_session(None, resume=session, progress=False, device_url="bench://rig-1")
    assert s.status == "complete" and verify(session).ok
    pd.testing.assert_frame_equal(_rows(session), _rows(reference))


@pytest.mark.parametrize("backend, says", [
    (OldRig("old://x"), ["members: lacks reproducible, sample_period_s, max_batch, run_batch"]),
    (BenchRig("bench://x", fault="raise-after-1"),
     ["run_batch: run_batch raised ValueError (the rig's ADC overflowed on trial 3): a "
      "backend reports its failures as DeviceError"]),
    (BenchRig("bench://x", fault="wrong-seed"),
     ["run_trial: a result of seed 2, not of the seed asked for (1)"]),
    (BenchRig("bench://x", fault="wrong-features"),
     ["run_trial: features are not those of the recorded traces"]),
    (BenchRig("bench://x", fault="noisy"),
     ["reproducible: two trials of one spec, press and seed (1) differ (u_m_s)",
      "reproducible: after reset(seed=5) the trials run without a seed differ"]),
    (BenchRig("bench://x", fault="no-close"),
     ["close: a closed backend ran a trial: it must raise DeviceError",
      "context manager: the backend ran a trial after its with block"]),
])
def test_check_backend_names_what_a_backend_breaks(backend, says):
    with pytest.raises(BackendCheckError) as exc:
        check_backend(backend)
    assert isinstance(exc.value, DeviceError) and "\n" not in str(exc.value)
    for said in says:
        assert any(p.startswith(said) for p in exc.value.problems), exc.value.problems
