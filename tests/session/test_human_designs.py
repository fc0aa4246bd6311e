"""The design tools through whole sessions (issue 25): a 2IFC session, a blocked one that
repeats invalid presses, each answered by the model and by a scripted person; resume after
a stop equals a run straight through, same seed same everything, a missing trace recomputed
and checked (both presses of a 2IFC trial), verify, the report's summary, exports."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from support import interrupt_after

from psychoclick.api import simulate_study
from psychoclick.record.format import seed_columns
from psychoclick.session.responders import Response
from psychoclick.session.runner import run_session
from psychoclick.session.verify import verify

TWO = """name: two
seed: 31
participants: {count: 2}
response: {task: 2ifc, confidence: 1-4}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 3, practice: [C1]}
"""

BLOCKED = """name: blocked
seed: 17
participants: {count: 3}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2, f1_n: 1.6, f2_n: 1.9}
design:
  repetitions: 3
  practice: [C1]
  blocks: {A: [C1], B: [C2]}
  counterbalance: latin-square
  catch: {rate: 0.2, min_gap: 1}
  repeat_invalid: true
"""


def _write(tmp_path: Path, name: str, text: str) -> Path:
    f = tmp_path / f"{name}.yaml"
    f.write_text(text)
    return f


def _trials(session: Path) -> pd.DataFrame:
    df = pd.read_csv(session / "trials.csv", keep_default_na=False, dtype=str)
    return df[seed_columns(df.columns)]


@pytest.mark.parametrize("text", [TWO, BLOCKED], ids=["2ifc", "blocked"])
def test_a_stopped_session_resumes_to_the_same_record_as_one_run_straight(tmp_path, text):
    f = _write(tmp_path, "p", text)
    straight = run_session(f, out=tmp_path / "a", progress=False)
    assert straight.status == "complete" and verify(straight.path).ok
    twice = run_session(f, out=tmp_path / "b", progress=False)
    pd.testing.assert_frame_equal(_trials(straight.path), _trials(twice.path))  # same seed
    stopped = run_session(f, out=tmp_path / "c", progress=False, on_trial=interrupt_after(5))
    assert stopped.status == "aborted"
    resumed = run_session(None, resume=stopped.path, progress=False)
    assert resumed.status == "complete"
    pd.testing.assert_frame_equal(_trials(resumed.path), _trials(straight.path))
    pd.testing.assert_frame_equal(pd.read_parquet(resumed.path / "traces.parquet"),
                                  pd.read_parquet(straight.path / "traces.parquet"))
    # the rows simulate_study gives (the library's path) are the session's
    rows = simulate_study(f)
    text_rows = _trials(straight.path)

    def text(v) -> str:  # as trials.csv writes it
        if pd.isna(v):
            return ""
        if isinstance(v, bool):
            return str(v)
        return repr(float(v)) if isinstance(v, float) else str(v)

    for c in ("condition", "response", "correct", "stimulus_interval", "repeat_of", "valid",
              "block_name", "second_interval_start_s"):
        assert [text(v) for v in rows[c]] == list(text_rows[c]), c


def test_a_2ifc_session_stores_both_presses_and_recomputes_them(tmp_path):
    f = _write(tmp_path, "two", TWO)
    s = run_session(f, out=tmp_path / "out", progress=False, on_trial=interrupt_after(4))
    rows = pd.read_csv(s.path / "trials.csv", keep_default_na=False, dtype=str)
    assert set(rows.response) <= {"1", "2"} and (rows.reference_condition == "C0").all()
    assert (rows.confidence == "").all() and (rows.response_key == "").all()  # the model
    # a trace part lost: the resume recomputes both presses from their seeds and checks them
    part = next((s.path / "traces").iterdir())
    part.unlink()
    done = run_session(None, resume=s.path, progress=False)
    assert done.status == "complete" and verify(s.path).ok
    traces = pd.read_parquet(s.path / "traces.parquet")
    all_rows = pd.read_csv(s.path / "trials.csv", keep_default_na=False, dtype=str)
    for _, r in all_rows.iterrows():
        t = traces[(traces.participant == r.participant)
                   & (traces.trial_index == int(r.trial_index))].t_s
        start = float(r.second_interval_start_s)
        assert t.is_monotonic_increasing and t.min() < start <= t.max()
        assert t.min() < float(r.t_f1_s) < t.max()  # the row's times are on the trace's time


def test_a_person_answers_2ifc_with_ratings_and_the_report_says_so(tmp_path):
    f = _write(tmp_path, "two", TWO)
    keys = iter("2121211221" * 4)

    def person(p, draw, result, i, n):
        assert draw.stimulus_interval in (1, 2) and n == 7  # per participant: 1 + 2 x 3
        key = next(keys)
        return Response(answer=int(key), key=key, rt_s=0.5, confidence=1 + i % 4)

    s = run_session(f, out=tmp_path / "out", progress=False, responder=person)
    rows = pd.read_csv(s.path / "trials.csv", keep_default_na=False, dtype=str)
    assert list(rows.confidence[:4]) == ["1", "2", "3", "4"] and set(rows.responder) == {"human"}
    for _, r in rows.iterrows():
        assert (r.correct == "True") == (r.response == r.stimulus_interval)
    from analysis.report import report

    out = tmp_path / "report"
    report([s.path], out=out, formats=("md",), bootstrap=20)
    text = (out / "report.md").read_text().replace("\\_", "_")  # Markdown's escapes
    assert "Two-interval forced choice" in text and "reference (C0)" in text
    assert "Confidence ratings after each answer, on 1-4" in text
    stats = json.loads((out / "stats.json").read_text())
    assert stats["data"]["n_analysed"] == 12  # 2 x 6 main trials, every one analysed


def test_a_blocked_session_with_invalid_presses_is_reported(tmp_path):
    f = _write(tmp_path, "blocked", BLOCKED)
    s = run_session(f, out=tmp_path / "out", progress=False)
    rows = pd.read_csv(s.path / "trials.csv", keep_default_na=False, dtype=str)
    invalid = rows[rows.valid == "False"]
    assert len(invalid) > 0 and (rows.repeat_of != "").sum() > 0
    meta = json.loads((s.path / "session.json").read_text())
    assert meta["n_trials_planned"] is None  # repeats make the count the presses' to say
    from analysis.report import report

    out = tmp_path / "report"
    report([s.path], out=out, formats=("md",), bootstrap=20)
    text = (out / "report.md").read_text().replace("\\_", "_")  # Markdown's escapes
    assert "counterbalanced across participants by a Williams design" in text
    assert f"Invalid presses (no_f1): {len(invalid)}, recorded and not analysed" in text
    assert f"{len(invalid)} invalid presses, " in text
    assert "Catch trials (C0) placed at random" in text
    stats = json.loads((out / "stats.json").read_text())
    main = rows[(rows.is_practice == "False") & (rows.valid == "True")]
    assert stats["data"]["n_analysed"] == len(main)


def test_a_2ifc_session_exports_each_press_as_its_own_recording(tmp_path):
    from psychoclick.cli import main as cli

    f = _write(tmp_path, "two", TWO.replace("count: 2", "count: 1"))
    s = run_session(f, out=tmp_path / "out", progress=False)
    out = tmp_path / "bids"
    assert cli.main(["export", str(s.path), "--out", str(out)]) == 0
    names = sorted(p.name for p in (out / "sub-P01" / "beh").iterdir())
    assert "sub-P01_task-two_recording-trial000interval1_physio.tsv.gz" in names
    assert "sub-P01_task-two_recording-trial000interval2_physio.tsv.gz" in names
    side = json.loads((out / "sub-P01" / "beh" /
                       "sub-P01_task-two_recording-trial000interval2_physio.json").read_text())
    assert side["SamplingFrequency"] == 10000
