"""Sessions that cannot lie (issue 13): one writer, atomic life cycle, verified resume,
repairs, and the verify command."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from support import HANG_S, interrupt_after

from psychoclick.errors import SessionError
from psychoclick.record.files import Confined
from psychoclick.record.format import seed_columns
from psychoclick.session import lifecycle, runner
from psychoclick.session.lock import SessionLock, SessionLockedError
from psychoclick.session.runner import run_session
from psychoclick.session.store import parse_part_name, part_name
from psychoclick.session.verify import verify
from psychoclick.viewer.recording import RerunRecording

SMALL = """name: small
seed: 11
participants: {count: 3}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 2, order: random, practice: [C1]}
"""


@pytest.fixture
def protocol(tmp_path):
    f = tmp_path / "small.yaml"
    f.write_text(SMALL)
    return f


def _cli(*args, timeout=HANG_S):
    return subprocess.run([sys.executable, "-m", "psychoclick", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def _trials(session: Path) -> pd.DataFrame:
    df = pd.read_csv(session / "trials.csv", keep_default_na=False)
    return df[seed_columns(df.columns)]


def _aborted(protocol, out, after=8):
    s = run_session(protocol, out=out, progress=False, on_trial=interrupt_after(after))
    assert s.status == "aborted"
    return s.path


@pytest.fixture
def reference(protocol, tmp_path):
    return run_session(protocol, out=tmp_path / "ref", progress=False).path


def _same_as(session: Path, ref: Path) -> None:
    pd.testing.assert_frame_equal(_trials(session), _trials(ref))
    pd.testing.assert_frame_equal(pd.read_parquet(session / "traces.parquet"),
                                  pd.read_parquet(ref / "traces.parquet"))
    assert verify(session).ok, verify(session).problems


def test_a_complete_session_verifies_and_records_its_hashes(reference):
    check = verify(reference)
    assert check.ok and check.status == "complete" and check.n_rows == 21
    meta = json.loads((reference / "session.json").read_text())
    assert set(meta["files"]) == {"trials.csv", "traces.parquet"} and meta["recording"] is False
    r = _cli("verify", reference)
    assert r.returncode == 0 and "verifies (complete, 21 trial(s))" in r.stdout


def test_verify_names_what_is_wrong(reference, tmp_path):
    (reference / "traces.parquet").unlink()
    with open(reference / "trials.csv", "a") as fh:
        fh.write("small-x,P01,3,0,C1,Fal")
    r = _cli("verify", reference)
    assert r.returncode == 1
    err = r.stderr
    assert "traces.parquet is missing" in err and "the last line is torn" in err
    assert "21 recorded trial(s) have no traces" in err and "Traceback" not in err


def test_a_second_writer_is_refused_and_the_data_untouched(protocol, tmp_path):
    session = _aborted(protocol, tmp_path / "s")
    before = (session / "trials.csv").read_bytes()
    with SessionLock(session):
        r = _cli("run", "--resume", session, "--no-rerun")
        assert r.returncode == 1
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and f"process {os.getpid()}" in lines[0]
        with pytest.raises(SessionLockedError):
            with SessionLock(session):
                pass
    assert (session / "trials.csv").read_bytes() == before
    assert json.loads((session / "session.json").read_text())["status"] == "aborted"


def test_two_resumes_at_once_write_each_trial_once(protocol, tmp_path, reference):
    session = _aborted(protocol, tmp_path / "s", after=2)
    cmd = [sys.executable, "-m", "psychoclick", "run", "--resume", str(session), "--no-rerun"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    codes = sorted(p.wait(timeout=HANG_S) for p in procs)
    assert codes[0] == 0 and codes[1] in (0, 1)
    if codes[1] == 0:  # the second started after the first finished: "already complete"
        pass
    _same_as(session, reference)


def test_kill_during_finalize_then_resume_gives_the_same_files(protocol, tmp_path, reference,
                                                              monkeypatch):
    real = lifecycle.merge_traces

    def dies(*a, **k):
        real(*a, **k)
        raise SystemExit("killed after the merge")

    monkeypatch.setattr(lifecycle, "merge_traces", dies)
    with pytest.raises(SystemExit):
        run_session(protocol, out=tmp_path / "s", progress=False)
    monkeypatch.setattr(lifecycle, "merge_traces", real)
    (session,) = (tmp_path / "s").glob("small-*")
    meta = json.loads((session / "session.json").read_text())
    assert meta["status"] == "finalizing"
    assert not verify(session).ok or meta["status"] != "complete"
    s = run_session(None, resume=session, progress=False)
    assert s.status == "complete"
    _same_as(session, reference)


def test_a_recording_killed_mid_write_never_stands_under_its_name(protocol, tmp_path, monkeypatch):
    import psychoclick.viewer.recording as recording

    def killed(self, *a, **k):
        raise SystemExit("killed while recording")

    # the recording is logged while the trials run, and completed when they are done
    monkeypatch.setattr(recording.SessionRecorder, "finish", killed)
    with pytest.raises(SystemExit):
        run_session(protocol, out=tmp_path / "s", recording=RerunRecording(), progress=False)
    (session,) = (tmp_path / "s").glob("small-*")
    assert not (session / "recording.rrd").exists()
    assert (session / ".recording.rrd.partial.rrd").exists()
    assert json.loads((session / "session.json").read_text())["status"] == "finalizing"
    monkeypatch.undo()
    # the resume writes it from the files, one trial at a time
    assert run_session(None, resume=session, recording=RerunRecording(), progress=False).status == "complete"
    check = verify(session)
    assert check.ok and (session / "recording.rrd").stat().st_size > 100_000


def test_the_live_recording_is_the_recording_of_the_files(protocol, tmp_path):
    """A session recorded as it runs holds what a recording of its stored files holds
    (a resumed session is recorded from them): same entities, rows and values."""
    from rerun.chunk import RrdReader

    from psychoclick.viewer.recording import write_session_recording

    session = run_session(protocol, out=tmp_path / "s", recording=RerunRecording(), progress=False).path
    meta = json.loads((session / "session.json").read_text())
    again = write_session_recording(tmp_path / "again.rrd", session, session_meta=meta)

    def content(path):
        tables = {}
        for chunk in RrdReader(path).stream().to_chunks():
            batch = chunk.to_record_batch()
            names = [n for n in batch.schema.names if not n.startswith("rerun.")
                     and "properties" not in chunk.entity_path]
            tables.setdefault(chunk.entity_path, []).append(batch.select(names).to_pylist())
        return {k: sorted(map(repr, sum(v, []))) for k, v in tables.items()
                if k not in ("/session", "/__properties/session")}

    live, files = content(session / "recording.rrd"), content(again)
    assert set(live) == set(files)
    for path in live:
        assert live[path] == files[path], path


def test_deleted_trace_parts_are_recomputed_from_their_seeds(protocol, tmp_path, reference):
    session = _aborted(protocol, tmp_path / "s", after=10)
    parts = sorted((session / "traces").glob("*.arrow"))
    for p in parts[:3]:
        p.unlink()
    assert len(verify(session).missing_traces) == 3
    assert run_session(None, resume=session, progress=False).status == "complete"
    _same_as(session, reference)


def test_a_complete_session_without_its_traces_is_repaired(tmp_path, protocol, reference):
    s = run_session(protocol, out=tmp_path / "s", progress=False).path
    (s / "traces.parquet").unlink()
    assert not verify(s).ok
    assert run_session(None, resume=s, progress=False).status == "complete"
    _same_as(s, reference)


def test_a_missing_trace_whose_row_was_altered_is_not_invented(protocol, tmp_path):
    session = _aborted(protocol, tmp_path / "s", after=10)
    rows = pd.read_csv(session / "trials.csv", keep_default_na=False, dtype=str)
    victim = rows.iloc[4]
    rows.loc[4, "peak_force_n"] = "9.99"
    rows.to_csv(session / "trials.csv", index=False)
    (session / "traces" / part_name(victim["participant"], int(victim["trial_index"]))).unlink()
    # protocol.yaml and session.json are intact: only the row lies, and its hash says so
    with pytest.raises(SessionError, match="line 6 .*does not match the record's hash chain"):
        run_session(None, resume=session, progress=False)
    assert not (session / "traces" / part_name(victim["participant"], int(victim["trial_index"]))).exists()


def test_a_recomputed_trace_that_differs_from_its_row_is_not_kept(protocol, tmp_path,
                                                                  monkeypatch):
    """A trial recomputed from its seed must reproduce its (chained) row, else its trace is
    not invented: the repair stops and names the trial."""
    session = _aborted(protocol, tmp_path / "s", after=10)
    rows = pd.read_csv(session / "trials.csv", keep_default_na=False, dtype=str)
    victim = rows.iloc[4]
    part = session / "traces" / part_name(victim["participant"], int(victim["trial_index"]))
    part.unlink()
    real = runner._redo

    def drifted(*a, **k):
        redo = real(*a, **k)
        return lambda pid, index: (lambda r: (r[0], {**r[1], "peak_force_n": 9.99}))(redo(pid, index))

    monkeypatch.setattr(runner, "_redo", drifted)
    with pytest.raises(SessionError, match="cannot be recomputed"):
        run_session(None, resume=session, progress=False)
    assert not part.exists()


def test_resume_refuses_a_swapped_protocol_another_protocol_or_seed(protocol, tmp_path):
    session = _aborted(protocol, tmp_path / "s")
    other = tmp_path / "other.yaml"
    other.write_text(SMALL.replace("repetitions: 2", "repetitions: 3"))
    r = _cli("run", other, "--resume", session, "--no-rerun")
    assert r.returncode == 1 and "not the protocol this session was started with" in r.stderr
    r = _cli("run", "--resume", session, "--seed", "999", "--no-rerun")
    assert r.returncode == 1 and "this session runs with seed 11" in r.stderr
    r = _cli("run", protocol, "--resume", session, "--seed", "11", "--no-rerun")
    assert r.returncode == 0, r.stderr  # the same protocol and seed are fine
    session2 = _aborted(protocol, tmp_path / "s2")
    record = session2 / "protocol.yaml"
    record.write_text(record.read_text().replace("repetitions: 2", "repetitions: 3"))
    before = (session2 / "trials.csv").read_bytes()
    r = _cli("run", "--resume", session2, "--no-rerun")
    assert r.returncode == 1 and "changed after the session started" in r.stderr
    assert (session2 / "trials.csv").read_bytes() == before
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("content", ["", "garbage{", "[1, 2]", '{"status": "running"}',
                                     '{"session": "x", "seed": -1, "status": "running", '
                                     '"protocol_sha256": "0"}'])
def test_a_damaged_session_json_is_one_line(protocol, tmp_path, content):
    session = _aborted(protocol, tmp_path / "s")
    (session / "session.json").write_text(content)
    r = _cli("run", "--resume", session, "--no-rerun")
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    assert "session.json" in r.stderr and "Traceback" not in r.stderr


def test_participants_given_twice_or_unknown_or_empty(protocol, tmp_path):
    for arg, words in (("P01,P01", "more than once"), ("P99", "unknown participant"),
                       (",", "names no participant")):
        r = _cli("run", protocol, "--participants", arg, "--out", tmp_path / "o", "--no-rerun")
        assert r.returncode in (1, 2) and words in r.stderr, r.stderr
        assert "Traceback" not in r.stderr
        assert not (tmp_path / "o").exists() or not list((tmp_path / "o").glob("small-*"))


def test_a_failed_start_leaves_no_session_directory(protocol, tmp_path, monkeypatch):
    import psychoclick.session.runner as runner

    def boom(*a, **k):
        raise SystemExit("killed before session.json")

    monkeypatch.setattr(runner, "write_meta", boom)
    with pytest.raises(SystemExit):
        run_session(protocol, out=tmp_path / "o", progress=False)
    assert list((tmp_path / "o").iterdir()) == []


def test_trace_parts_stay_inside_the_session(tmp_path):
    assert parse_part_name(part_name("P_01", 7)) == ("P_01", 7)
    assert parse_part_name("junk.arrow") is None
    with Confined(tmp_path) as root:  # a name is one component: no way out of the directory
        for hostile in ("../../ESCAPED", "/abs/P01"):
            with pytest.raises(SessionError, match="not a file name inside the session"):
                root.write_atomic(part_name(hostile, 0), b"x")
    assert list(tmp_path.iterdir()) == []


def test_an_interactive_session_is_recorded_from_its_files(protocol, tmp_path):
    """An undo takes a stored trial back, so a session with a responder is recorded when it
    completes, from its files: the recording holds exactly the rows of trials.csv."""
    from rerun.chunk import RrdReader

    undone = []

    def responder(person, draw, result, i, n):
        if i == 2 and not undone:
            undone.append(i)
            return "undo"
        return draw.planned.trial_index % 2 == 0

    s = run_session(protocol, out=tmp_path / "s", responder=responder, recording=RerunRecording(),
                    progress=False)
    assert s.status == "complete" and undone and verify(s.path).ok
    rows = pd.read_csv(s.path / "trials.csv", keep_default_na=False)
    recorded = []
    for chunk in RrdReader(s.path / "recording.rrd").stream().to_chunks():
        if chunk.entity_path == "/trials":
            batch = chunk.to_record_batch()
            recorded += list(zip((v[0] for v in batch["participant"].to_pylist()),
                                 (v[0] for v in batch["trial_index"].to_pylist()), strict=True))
    assert recorded == list(zip(rows["participant"], rows["trial_index"], strict=True))
