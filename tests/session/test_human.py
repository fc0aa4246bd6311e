"""A person answers a session (issue 18): the key as typed and the response time are
recorded, an invalid key is asked again, a stop keeps the session resumable; with stdin and
stdout piped, and through the runner in this process. On a real terminal, key by key:
test_human_terminal.py (issue 25)."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest
from support import HANG_S

from psychoclick.session.responders import Response, TerminalResponder, as_response
from psychoclick.session.runner import run_session

ROOT = Path(__file__).resolve().parents[2]

TINY = """name: tiny
seed: 5
participants: {count: 1}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
design: {repetitions: 2, practice: [C1]}
"""
N_TRIALS = 5  # 1 practice + 2 conditions x 2 repetitions

PERSON = SimpleNamespace(id="P01")
TRIAL = SimpleNamespace(planned=SimpleNamespace(is_practice=False))


def _clock(*times):
    it = iter(times)
    return lambda: next(it)


def _ask(lines: str, clock, n=4):
    out = io.StringIO()
    reply = TerminalResponder(io.StringIO(lines), out, clock=clock)(PERSON, TRIAL, None, 1, n)
    return reply, out.getvalue()


# ------------------------------------------------------------------ the responder alone

def test_the_answer_key_as_typed_and_the_response_time():
    reply, shown = _ask("Y\n", _clock(10.0, 10.8125))
    assert reply == Response(answer=True, key="Y", rt_s=0.8125)
    assert shown == TerminalResponder.PROMPT + "Y\n"  # the question alone, the answer echoed
    reply, _ = _ask("no\n", _clock(0.0, 2.5))
    assert reply == Response(answer=False, key="no", rt_s=2.5)


def test_an_invalid_key_is_asked_again_in_one_line_and_blank_lines_are_ignored():
    reply, shown = _ask("x\n\n \nn\n", _clock(0.0, 1.0))
    assert reply == Response(answer=False, key="n", rt_s=1.0)
    lines = shown.splitlines()
    assert lines.count("not an answer: x - please answer y, n, u, p or q") == 1
    assert sum(TerminalResponder.PROMPT in line for line in lines) == 2


def test_the_time_paused_is_not_response_time():
    # asked at 0; p at 1 (pause starts at 1.5), Enter at 61.5; y at 62
    reply, shown = _ask("p\n\ny\n", _clock(0.0, 1.5, 61.5, 62.0))
    assert reply.rt_s == pytest.approx(2.0) and reply.key == "y"
    assert "paused - press Enter to continue" in shown


def test_undo_quit_and_end_of_input():
    assert _ask("u\n", _clock(0.0))[0] == "undo"
    for lines in ("q\n", ""):
        with pytest.raises(KeyboardInterrupt):
            _ask(lines, _clock(0.0))


def test_responses_and_what_a_responder_may_return():
    assert as_response(True) == Response(answer=True, key="", rt_s=None)
    r = Response(answer=False, key="n", rt_s=0.5)
    assert as_response(r) is r
    with pytest.raises(TypeError, match="a responder returns"):
        as_response("maybe")
    with pytest.raises(ValueError, match="'rt_s' must be >= 0"):
        Response(answer=True, rt_s=float("nan"))


def test_the_participant_model_records_no_key_and_no_response_time(tmp_path):
    f = tmp_path / "tiny.yaml"
    f.write_text(TINY)
    s = run_session(f, out=tmp_path / "out", progress=False)
    df = pd.read_csv(s.path / "trials.csv", keep_default_na=False, dtype=str)
    assert len(df) == N_TRIALS
    assert set(df.response_key) == {""} and set(df.rt_s) == {""}


# ------------------------------------------------------------------------- piped

def _env() -> dict:
    return {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


def _run_args(protocol: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "psychoclick", "run", str(protocol), "--out", str(out),
            "--participant", "human", "--no-rerun"]


def _rows(out: Path) -> pd.DataFrame:
    (session,) = out.glob("tiny-*")
    return pd.read_csv(session / "trials.csv", keep_default_na=False, dtype=str)


def test_answers_piped_in_and_the_output_piped_out(tmp_path):
    """No terminal at all: one line per answer, plain lines out (no escape codes)."""
    protocol = tmp_path / "tiny.yaml"
    protocol.write_text(TINY)
    out = tmp_path / "out"
    done = subprocess.run(_run_args(protocol, out), input="y\nwhat\nN\nyes\nn\ny\n",
                          capture_output=True, text=True, timeout=HANG_S, cwd=tmp_path, env=_env())
    assert done.returncode == 0, done.stderr
    assert "\x1b" not in done.stdout and "\x1b" not in done.stderr
    assert done.stdout.count(TerminalResponder.PROMPT) == N_TRIALS + 1
    assert "not an answer: what - please answer y, n, u, p or q" in done.stdout
    # no person reads a piped run's screens: printed, never waited on; each press says its
    # counter (per participant)
    for k in range(1, N_TRIALS + 1):
        assert f"trial {k}/{N_TRIALS} of P01 - press the plate" in done.stdout
    assert "First, a few practice trials." in done.stdout and "Thank you!" in done.stdout
    # the success table after the hand-over, on the experimenter's part of the output
    assert done.stdout.index("every participant is done") < done.stdout.index(
        "success per condition")
    df = _rows(out)
    assert list(df.response_key) == ["y", "N", "yes", "n", "y"]
    assert list(df.response) == ["yes", "no", "yes", "no", "yes"]
    assert all(0 <= float(t) < HANG_S for t in df.rt_s)


# ------------------------------------------------- through the runner, in this process

class Scripted:
    """A person's keys, scripted: each call answers with the next key (u: undo), rt_s from
    its position; after ``stop_after`` answers, Ctrl-C."""

    def __init__(self, keys: str, stop_after: int | None = None):
        self.keys, self.stop_after, self.calls = list(keys), stop_after, 0

    def __call__(self, person, draw, result, i, n):
        if self.stop_after is not None and self.calls == self.stop_after:
            raise KeyboardInterrupt
        key = self.keys.pop(0)
        self.calls += 1
        if key == "u":
            return "undo"
        return Response(answer=key.lower() == "y", key=key, rt_s=0.5 + self.calls / 8)


def test_an_interrupted_session_keeps_the_answers_and_the_resume_adds_to_them(tmp_path):
    f = tmp_path / "tiny.yaml"
    f.write_text(TINY)
    s = run_session(f, out=tmp_path / "out", progress=False,
                    responder=Scripted("YnuN", stop_after=4))
    assert s.status == "aborted"
    first = pd.read_csv(s.path / "trials.csv", keep_default_na=False, dtype=str)
    # n at trial 1 was taken back (u) and answered N: rt_s is that of the new answer
    assert list(first.response_key) == ["Y", "N"] and list(first.rt_s) == ["0.625", "1.0"]
    done = run_session(None, resume=s.path, progress=False,
                       responder=Scripted("nyY"))
    assert done.status == "complete"
    rows = pd.read_csv(s.path / "trials.csv", keep_default_na=False, dtype=str)
    assert rows.iloc[:2].drop(columns="wall_time_utc").equals(first.drop(columns="wall_time_utc"))
    assert list(rows.response_key) == ["Y", "N", "n", "y", "Y"]
    assert list(rows.response) == ["yes", "no", "no", "yes", "yes"]


ADAPTIVE = """name: tinystair
seed: 4
participants: {count: 1}
conditions:
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
design:
  adaptive:
    condition: C1
    parameter: u_b_m_s
    procedures:
      s: {method: staircase, start: 0.3, step_sizes: [0.1], step_type: lin, n_up: 1,
          n_down: 1, min_value: 0.0, max_value: 0.5, n_reversals: 10, max_trials: 4}
"""


def test_an_adaptive_session_records_the_keys_and_follows_them(tmp_path):
    f = tmp_path / "a.yaml"
    f.write_text(ADAPTIVE)
    s = run_session(f, out=tmp_path / "out", progress=False,
                    responder=Scripted("yyun" + "n" * 10))
    assert s.status == "complete"
    rows = pd.read_csv(s.path / "trials.csv", keep_default_na=False, dtype=str)
    assert list(rows.response_key) == ["y", "n", "n", "n"]
    levels = [float(v) for v in rows.stimulus_level]
    assert levels == pytest.approx([0.3, 0.2, 0.3, 0.4])  # 1-up/1-down on the answers kept
    assert all(float(t) > 0 for t in rows.rt_s)
