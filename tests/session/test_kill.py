"""kill -9 at random instants of run, resume and finalize (issue 13): every row recorded
before the kill survives, and resuming (as often as it takes) ends with the files of an
uninterrupted run, verified."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from support import FUZZ, HANG_S

from psychoclick.record.format import seed_columns
from psychoclick.session.runner import run_session
from psychoclick.session.verify import verify

SMALL = """name: small
seed: 5
participants: {count: 2}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 2, order: random, practice: [C1]}
"""
#: kill instants, as fractions of an uninterrupted run's wall time (fixed: reproducible)
FRACTIONS = np.random.default_rng(13).uniform(0.05, 1.1, size=6).round(3).tolist()


def _cmd(*args):
    return [sys.executable, "-m", "psychoclick", *map(str, args)]


def _rows(session: Path) -> pd.DataFrame:
    path = session / "trials.csv"
    if not path.exists() or not path.read_text().strip():
        return pd.DataFrame()
    text = path.read_text()
    text = text[: text.rfind("\n") + 1]
    from io import StringIO

    df = pd.read_csv(StringIO(text), keep_default_na=False)
    return df[seed_columns(df.columns)]


def _kill_after(cmd, seconds: float) -> str:
    """Run ``cmd``, kill -9 it after ``seconds``; the session status it left ('' if none)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        proc.wait(timeout=seconds)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=HANG_S)
    return "killed" if proc.returncode == -signal.SIGKILL else "finished"


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("kill")
    protocol = tmp / "small.yaml"
    protocol.write_text(SMALL)
    t0 = time.monotonic()
    r = subprocess.run(_cmd("run", protocol, "--out", tmp / "ref"), capture_output=True,
                       timeout=HANG_S)
    assert r.returncode == 0, r.stderr
    (ref,) = (tmp / "ref").glob("small-*")
    return protocol, ref, time.monotonic() - t0


@pytest.mark.parametrize("fraction", FRACTIONS)
def test_kill_9_at_a_random_instant_then_resume(setup, tmp_path, fraction):
    protocol, ref, wall_s = setup
    out = tmp_path / "out"
    how = _kill_after(_cmd("run", protocol, "--out", out), fraction * wall_s)
    sessions = list(out.glob("small-*")) if out.exists() else []
    if not sessions:  # killed before the session existed: nothing was recorded, nothing shows
        FUZZ.tried("kill -9 before the session existed")
        assert not out.exists() or all(p.name.startswith(".") for p in out.iterdir())
        return
    (session,) = sessions
    status = json.loads((session / "session.json").read_text())["status"]
    kind = f"kill -9, session {status}" if how == "killed" else "run finished before the kill"
    FUZZ.tried(kind)
    before = _rows(session)
    # a resume killed too (at half its time), then one that finishes
    if status != "complete" or not verify(session).ok:
        _kill_after(_cmd("run", "--resume", session), 0.5 * fraction * wall_s)
        r = subprocess.run(_cmd("run", "--resume", session), capture_output=True, text=True,
                           timeout=HANG_S)
        if r.returncode != 0:
            assert "already complete (and verifies)" in r.stderr, r.stderr
    after = _rows(session)
    lost = 0 if before.empty else len(before.merge(after, how="left", indicator=True)
                                        .query("_merge == 'left_only'"))
    FUZZ.lost(lost, kind)
    assert lost == 0, f"{lost} recorded trial(s) lost ({how} at {fraction:.2f} x {wall_s:.1f} s, {status})"
    assert verify(session).ok, verify(session).problems
    pd.testing.assert_frame_equal(after, _rows(ref))
    pd.testing.assert_frame_equal(pd.read_parquet(session / "traces.parquet"),
                                  pd.read_parquet(ref / "traces.parquet"))
    assert (session / "recording.rrd").exists()


def test_in_process_reference_equals_the_cli(setup, tmp_path):
    protocol, ref, _ = setup
    s = run_session(protocol, out=tmp_path / "o", progress=False)
    pd.testing.assert_frame_equal(_rows(s.path), _rows(ref))
