"""Adaptive designs in sessions: trial by trial, resumable from trials.csv (issue 9)."""

from pathlib import Path

import pandas as pd
import pytest
from support import interrupt_after

from psychoclick.experiment.protocol import validate_file
from psychoclick.record.format import seed_columns
from psychoclick.session.runner import run_session

ROOT = Path(__file__).resolve().parents[2]

SMALL = """name: stair
seed: 5
participants: {count: 2}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
design:
  practice: [C1]
  adaptive:
    condition: C1
    parameter: u_b_m_s
    catch_condition: C0
    catch_every: 4
    procedures:
      s1: {method: staircase, start: 0.3, step_sizes: [0.1, 0.05], step_type: lin, n_up: 1,
           n_down: 2, min_value: 0.01, max_value: 0.5, n_reversals: 4, max_trials: 20}
      q1: {method: quest, start_guess: 0.15, start_sd: 0.1, gamma: 0.03, p_threshold: 0.75,
           psychometric: normal, grain: 0.005, range: 0.5, n_trials: 12, min_value: 0.01,
           max_value: 0.5}
      q2: {method: quest, scale: log10, start_guess: -0.82, start_sd: 0.3, gamma: 0.03,
           p_threshold: 0.75, psychometric: normal, grain: 0.005, range: 3.0, n_trials: 8,
           min_value: -2.301, max_value: -0.301}
"""


@pytest.fixture
def protocol(tmp_path):
    f = tmp_path / "stair.yaml"
    f.write_text(SMALL)
    return f


def _trials(p: Path) -> pd.DataFrame:
    df = pd.read_csv(p / "trials.csv", keep_default_na=False)
    return df[seed_columns(df.columns)]


def test_shipped_adaptive_protocol_is_valid():
    loaded, errors, _ = validate_file(ROOT / "protocols" / "ub_staircase.yaml")
    assert loaded is not None and not errors


def test_levels_follow_the_answers(protocol, tmp_path):
    s = run_session(protocol, out=tmp_path, progress=False)
    df = _trials(s.path)
    st = df[df.procedure == "s1"]
    for _pid, g in st.groupby("participant"):
        levels = g.stimulus_level.astype(float).tolist()
        answers = (g.response == "yes").tolist()
        assert levels[0] == 0.3
        # 1-up: a "no" always raises the next level (until max)
        for k in range(len(levels) - 1):
            if not answers[k]:
                assert levels[k + 1] >= levels[k]
    assert set(df[df.condition == "C0"].procedure) == {""}
    assert (df[df.procedure == "q1"].groupby("participant").size() == 12).all()
    # scale: log10: the levels are 10**x m/s, the first at 10**start_guess
    q2 = df[df.procedure == "q2"]
    assert (q2.groupby("participant").size() == 8).all()
    assert (q2.groupby("participant").stimulus_level.first().astype(float) == 10**-0.82).all()
    levels = q2.stimulus_level.astype(float)
    assert ((levels >= 10**-2.301) & (levels <= 10**-0.301)).all()
    assert (q2.u_b_m_s.astype(float) == levels).all()
    # the catch condition comes every 4th non-practice trial
    p1 = df[(df.participant == "P01") & ~df.is_practice]
    assert list(p1.condition.iloc[3::4].unique()) == ["C0"]


def test_adaptive_resume_equals_uninterrupted(protocol, tmp_path):
    s = run_session(protocol, out=tmp_path / "a", progress=False, on_trial=interrupt_after(17))
    assert s.status == "aborted"
    r = run_session(None, resume=s.path, progress=False)
    ref = run_session(protocol, out=tmp_path / "b", progress=False)
    pd.testing.assert_frame_equal(_trials(r.path), _trials(ref.path))
    pd.testing.assert_frame_equal(pd.read_parquet(r.path / "traces.parquet"),
                                  pd.read_parquet(ref.path / "traces.parquet"))


def test_adaptive_errors_are_reported(tmp_path):
    bad = SMALL.replace("n_down: 2", "n_dwn: 2").replace("catch_condition: C0", "catch_condition: C9")
    f = tmp_path / "bad.yaml"
    f.write_text(bad)
    _, errors, _ = validate_file(f)
    text = "\n".join(errors)
    assert "design.adaptive.catch_condition: names no condition (got 'C9')" in text
    assert "design.adaptive.procedures.s1" in text and "n_dwn" in text and "did you mean" in text


def test_interleaved_staircases_per_condition(tmp_path):
    text = SMALL.replace("  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}\n",
                         "  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}\n"
                         "  C1_60: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2,"
                         " ellipse_phase_deg: 60}\n")
    text = text.replace("      q1: {method: quest,", "      q1: {condition: C1_60, method: quest,")
    f = tmp_path / "multi.yaml"
    f.write_text(text)
    s = run_session(f, out=tmp_path, progress=False)
    df = _trials(s.path)
    assert set(df[df.procedure == "q1"].condition) == {"C1_60"}
    assert set(df[df.procedure == "s1"].condition) == {"C1"}
    assert set(df[df.procedure == "q1"].ellipse_phase_deg) == {60.0}
