"""psychoclick monitor (issue 25): the experimenter's view from the session's files, read as
they grow, never written."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

from psychoclick.cli import main as cli
from psychoclick.session.monitor import SessionWatch, monitor_text
from psychoclick.session.runner import run_session
from psychoclick.session.screens import progress_of

META = {"session": "s-1", "protocol_name": "p", "responder": "human", "status": "running",
        "participant_ids": ["P01", "P02"]}


def _row(p, t, condition, *, correct=True, valid=True, practice=False, rt="0.5", repeat="",
         block_name="", when="2025-01-01T12:00:00.000000Z"):
    return {"participant": p, "trial_index": str(t), "condition": condition,
            "correct": str(correct), "valid": str(valid), "is_practice": str(practice),
            "rt_s": rt, "repeat_of": repeat, "response": "yes", "flags": "" if valid else "no_f1",
            "block_name": block_name, "wall_time_utc": when, "confidence": ""}


def test_the_view_says_where_the_session_is_and_each_participants_progress():
    rows = [_row("P01", 0, "C1", practice=True), _row("P01", 1, "C1"),
            _row("P01", 2, "C0", correct=False), _row("P01", 3, "C1", valid=False),
            _row("P01", 4, "C1", repeat="3", block_name="A")]
    now = dt.datetime(2025, 1, 1, 12, 0, 7, tzinfo=dt.UTC)
    text = monitor_text(META, rows, {"P01": 6, "P02": 6}, now=now)
    assert "now: P01, trial 5/7 recorded (main, block A), last answer 7 s ago" in text
    # the repeat of the invalid press adds a trial to P01's plan: 6 + 1
    assert "P01         5/7" in text and "P02         0/6" in text
    assert "INVALID (no_f1)" in text and "repeats #4" in text
    assert "C0 0% (0/1)  C1 100% (2/2)" in text  # valid main trials only
    done = [_row("P01", t, "C1") for t in range(6)]
    assert "now: P01 done (trial 6/6 of P01); next: P02 (hand-over)" in monitor_text(
        META, done, {"P01": 6, "P02": 6})
    assert "now: waiting for P01's first trial" in monitor_text(META, [], {"P01": 6, "P02": 6})


def test_a_participants_progress_counts_per_participant():
    p = progress_of("P02", [_row("P02", 0, "C1", practice=True), _row("P02", 1, "C0")], 33)
    assert p.counter() == "trial 2/33 of P02" and p.counter(next_trial=True) == "trial 3/33 of P02"
    assert p.practice == 1 and not p.complete


def _listing(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_mtime_ns, p.stat().st_size)
            for p in root.rglob("*")}


def test_the_monitor_reads_and_never_writes(tmp_path, capsys):
    f = tmp_path / "p.yaml"
    f.write_text("""name: watched
seed: 2
participants: {count: 2}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
design: {repetitions: 2, practice: [C1]}
""")
    s = run_session(f, out=tmp_path / "out", progress=False)
    (s.path / ".lock").unlink(missing_ok=True)
    before = _listing(s.path)
    watch = SessionWatch(s.path)
    text = watch.view()
    assert watch.complete and watch.n_rows == 10
    assert "status complete" in text and "P02         5/5 done" in text
    assert cli.main(["monitor", str(s.path), "--once"]) == 0
    assert "psychoclick monitor - watched-" in capsys.readouterr().out
    # refreshing until the session is complete: here at once
    assert cli.main(["monitor", str(s.path), "--interval", "0.1"]) == 0
    assert _listing(s.path) == before  # no file, no lock, no change
    assert cli.main(["monitor", str(s.path), "--interval", "0"]) == 1
