"""Sessions: files, determinism, crash safety and resume, Ctrl-C (issue 5). A person at the
terminal: test_human.py and, key by key on a real terminal, test_human_terminal.py."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from support import HANG_S, interrupt_after

from psychoclick.record.format import seed_columns
from psychoclick.session.runner import run_session

SMALL = """name: small
seed: 11
participants: {count: 3}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 2, order: random, practice: [C1]}
reference:
  table: {C1: {median_pct: 100}}
"""


@pytest.fixture
def protocol(tmp_path):
    f = tmp_path / "small.yaml"
    f.write_text(SMALL)
    return f


def _trials(session: Path) -> pd.DataFrame:
    df = pd.read_csv(session / "trials.csv", keep_default_na=False)
    return df[seed_columns(df.columns)]


def test_session_files_and_contents(protocol, tmp_path):
    s = run_session(protocol, out=tmp_path / "out", progress=False)
    assert s.status == "complete" and s.n_trials == 3 * 7
    names = {p.name for p in s.path.iterdir()}
    assert {"protocol.yaml", "session.json", "trials.csv", "traces.parquet"} <= names
    meta = json.loads((s.path / "session.json").read_text())
    assert meta["status"] == "complete" and meta["seed"] == 11 and len(meta["protocol_sha256"]) == 64
    assert {"numpy", "rerun-sdk", "psychoclick"} <= set(meta["versions"]) and meta["ended_utc"]
    df = pd.read_csv(s.path / "trials.csv", keep_default_na=False)
    # the run summary's counts: practice rows are recorded, the table is on the others
    assert s.n_practice == int(df["is_practice"].astype(bool).sum())
    need = {"session", "participant", "trial_index", "block", "condition", "is_practice",
            "response", "correct", "f1_n", "f2_n", "u_b_m_s", "u_l_m_s", "t_f1_s", "t_f2_s",
            "t_release_s", "flags", "peak_force_n", "lateral_step_n", "friction_drop", "seed",
            "p_yes"}
    assert need <= set(df.columns)
    assert set(df.response) <= {"yes", "no"} and df.is_practice.sum() == 3
    traces = pd.read_parquet(s.path / "traces.parquet")
    for (pid, ti), g in traces.groupby(["participant", "trial_index"]):
        row = df[(df.participant == pid) & (df.trial_index == ti)].iloc[0]
        if row.t_f1_s != "":
            assert g.t_s.min() <= float(row.t_f1_s) <= g.t_s.max()
            assert g.t_s.max() >= float(row.t_release_s) + 0.049
    # the resolved protocol is self-contained: defaults filled in, population inlined
    resolved = (s.path / "protocol.yaml").read_text()
    assert "threshold_median_n" in resolved and "f2_n: 0.7" in resolved


def test_same_seed_same_table_and_traces(protocol, tmp_path):
    a = run_session(protocol, out=tmp_path / "a", progress=False)
    b = run_session(protocol, out=tmp_path / "b", progress=False)
    pd.testing.assert_frame_equal(_trials(a.path), _trials(b.path))
    pd.testing.assert_frame_equal(pd.read_parquet(a.path / "traces.parquet"),
                                  pd.read_parquet(b.path / "traces.parquet"))
    c = run_session(protocol, out=tmp_path / "c", seed=12, progress=False)
    assert not _trials(c.path).equals(_trials(a.path))
    df = _trials(a.path)
    orders = {p: tuple(g.sort_values("trial_index").condition) for p, g in df.groupby("participant")}
    assert len(set(orders.values())) > 1  # different participants, different orders


def test_a_session_is_never_overwritten(protocol, tmp_path):
    a = run_session(protocol, out=tmp_path, progress=False)
    b = run_session(protocol, out=tmp_path, progress=False)
    assert a.path != b.path and a.path.exists() and b.path.exists()


def test_participant_subset_gives_the_same_people(protocol, tmp_path):
    full = _trials(run_session(protocol, out=tmp_path / "f", progress=False).path)
    sub = _trials(run_session(protocol, out=tmp_path / "s", participant_ids=["P02"],
                              progress=False).path)
    pd.testing.assert_frame_equal(full[full.participant == "P02"].reset_index(drop=True), sub)


def test_ctrl_c_aborts_keeps_data_and_resume_completes(protocol, tmp_path):
    from psychoclick.session.runner import run_session as run

    s = run(protocol, out=tmp_path / "x", progress=False, on_trial=interrupt_after(5))
    assert s.status == "aborted"
    assert json.loads((s.path / "session.json").read_text())["status"] == "aborted"
    assert len(pd.read_csv(s.path / "trials.csv")) == 5
    r = run(None, resume=s.path, progress=False)
    assert r.status == "complete" and r.path == s.path
    ref = run(protocol, out=tmp_path / "ref", progress=False)
    pd.testing.assert_frame_equal(_trials(r.path), _trials(ref.path))


def _rows(path: Path) -> int:
    try:
        return max(len(path.read_text().splitlines()) - 1, 0)
    except FileNotFoundError:
        return 0


@pytest.mark.slow
def test_kill_9_loses_at_most_the_trial_in_flight_and_resume_equals_uninterrupted(protocol, tmp_path):
    out = tmp_path / "k"
    cmd = [sys.executable, "-m", "psychoclick.cli.main", "run", str(protocol), "--out", str(out), "--no-rerun"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + HANG_S
    session = None
    while time.monotonic() < deadline:
        dirs = list(out.glob("small-*")) if out.exists() else []
        if dirs and _rows(dirs[0] / "trials.csv") >= 4:
            session = dirs[0]
            break
        if proc.poll() is not None:
            break
        time.sleep(0.005)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert session is not None, "the session did not start"
    before = _rows(session / "trials.csv")
    assert json.loads((session / "session.json").read_text())["status"] == "running"
    subprocess.run([sys.executable, "-m", "psychoclick.cli.main", "run", "--resume", str(session),
                    "--no-rerun"], check=True, capture_output=True)
    assert json.loads((session / "session.json").read_text())["status"] == "complete"
    ref = run_session(protocol, out=tmp_path / "ref", progress=False)
    resumed = _trials(session)
    assert len(resumed) >= before
    pd.testing.assert_frame_equal(resumed, _trials(ref.path))
    pd.testing.assert_frame_equal(pd.read_parquet(session / "traces.parquet"),
                                  pd.read_parquet(ref.path / "traces.parquet"))


def test_resume_drops_a_torn_last_line(protocol, tmp_path):
    s = run_session(protocol, out=tmp_path, progress=False, on_trial=interrupt_after(3))
    with open(s.path / "trials.csv", "a") as fh:
        fh.write("small-x,P01,99,0,C1,Fal")  # a row cut by kill -9
    r = run_session(None, resume=s.path, progress=False)
    ref = run_session(protocol, out=tmp_path / "ref", progress=False)
    pd.testing.assert_frame_equal(_trials(r.path), _trials(ref.path))
