"""People's sessions on a real terminal (issue 25), key by key: tmux renders what the person
sees, each test sends one key and waits for the screen it leads to (tests/terminal.py).

A paper-style session (instructions, practice, counterbalanced blocks, a break between
them, two participants with a hand-over only the experimenter's key passes) with the
experimenter's view on a second terminal (``psychoclick monitor``); an invalid press
presented again; a 2IFC trial with a confidence rating; a human session interrupted, then
resumed with the line psychoclick prints (no --participant), as a human session, from a
screen that says where it resumes. The screens are kept in ``SCREENS`` for the record (the
terminal's text at each step) and printed with ``-s``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd
import pytest
from terminal import Screen, flat, have_tmux, showing, waiting_at

from psychoclick.session.screens import confidence_question, question
from psychoclick.session.verify import verify

YES_NO = question("yes_no")
TWO = question("2ifc")
START = "[Enter] begin"
INSTRUCTIONS = "press a key to start"
BREAK = "break - press a key to continue"

#: the screens a test saw, by name (the report's capture-pane text)
SCREENS: dict[str, str] = {}


@pytest.fixture
def screens():
    if not have_tmux():
        pytest.skip("tmux not found: the terminal tests need a terminal emulator")
    made: list[Screen] = []

    def make(argv, cwd, **kw):
        made.append(Screen(argv, cwd, **kw))
        return made[-1]

    yield make
    for s in made:
        s.close()


def _run(protocol: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "psychoclick", "run", str(protocol), "--out", str(out),
            "--no-rerun", *extra]


def _rows(session: Path) -> pd.DataFrame:
    return pd.read_csv(session / "trials.csv", keep_default_na=False, dtype=str)


def _keep(name: str, shown: str) -> str:
    SCREENS[name] = "\n".join(line.rstrip() for line in shown.rstrip().splitlines())
    print(f"\n----- {name} -----\n{SCREENS[name]}")
    return shown


def _answer(screen: Screen, keys: str, prompt: str = YES_NO, start: int = 0) -> None:
    """Answer the next questions with ``keys``, one key each, each after its question."""
    for k, key in enumerate(keys, start=start):
        screen.wait(waiting_at(prompt, answered=k), f"question {k + 1}")
        screen.key(key)


PAPER_STYLE = """name: paperstyle
seed: 8
participants: {count: 2}
instructions:
  practice: Welcome! Press the plate, release it, and say whether you felt a click. Two practice trials first.
  main: Now the experiment. Answer as in the practice.
  end: Thank you, that was all. Please call the experimenter.
breaks: {between_blocks: true, text: Time for a short break.}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design:
  repetitions: 1
  practice: [C1, C0]
  blocks: {A: [C1, C0], B: [C2, C0]}
  counterbalance: latin-square
"""


def test_a_paper_style_session_with_two_people_and_the_experimenters_view(tmp_path, screens):
    protocol = tmp_path / "paperstyle.yaml"
    protocol.write_text(PAPER_STYLE)
    out = tmp_path / "out"
    s = screens(_run(protocol, out, "--participant", "human"), tmp_path)
    _keep("start", s.wait(showing(START), "the experimenter's start screen"))
    (session,) = out.glob("paperstyle-*")
    monitor = screens([sys.executable, "-m", "psychoclick", "monitor", str(session),
                       "--interval", "0.2"], tmp_path, height=24)
    monitor.wait(showing("now: waiting for P01's first trial"), "the monitor")
    s.key("Enter")
    shown = _keep("instructions (practice)", s.wait(showing(INSTRUCTIONS), "the instructions"))
    assert "Two practice trials first." in flat(shown) and "P01" not in shown
    s.key("Space")
    _answer(s, "yn")
    _keep("instructions (main)", s.wait(showing("Now the experiment.", INSTRUCTIONS), "main"))
    s.key("Space")
    _answer(s, "yn")
    shown = _keep("break between blocks", s.wait(showing(BREAK), "the break"))
    assert "Time for a short break." in flat(shown)
    _keep("monitor during P01's break",
          monitor.wait(showing("now: P01, trial 4/6 recorded (main, block"), "the monitor at trial 4"))
    s.key("Space")
    _answer(s, "yy", start=2)
    shown = _keep("thank you (participant)", s.wait(showing("Thank you, that was all."), "end"))
    assert "success" not in shown and "%" not in shown  # nothing of the experimenter's
    s.key("y")  # the participant's key does not pass the hand-over
    s.wait(showing("(the experimenter will take it from here)"), "the refusal")
    s.key("Space")
    s.key("C-e")  # the experimenter's key does
    shown = _keep("hand-over (experimenter)",
                  s.wait(showing("[experimenter] P01: 6 trials recorded", "next: P02"), "handover"))
    assert "[Enter] start P02" in flat(shown) and "success (valid main trials)" in flat(shown)
    assert len(_rows(session)) == 6  # the keys at the hand-over answered nothing
    s.key("Enter")
    shown = s.wait(showing("Two practice trials first.", INSTRUCTIONS), "P02's instructions")
    assert "P01" not in shown and "[experimenter]" not in shown  # a clean screen for P02
    s.key("Space")
    _answer(s, "ny")
    s.wait(showing("Now the experiment.", INSTRUCTIONS), "P02's main instructions")
    s.key("Space")
    _answer(s, "nn")
    s.wait(showing(BREAK), "P02's break")
    s.key("Space")
    _answer(s, "yn", start=2)
    s.wait(showing("Thank you, that was all."), "P02's end")
    s.key("C-e")
    _keep("last hand-over", s.wait(showing("every participant is done"), "the last hand-over"))
    s.key("Enter")
    assert s.exit_code() == 0
    shown = _keep("after the session (experimenter)", s.text())
    assert "success per condition" in flat(shown)
    _keep("monitor at the end", monitor.wait(showing("status complete"), "the monitor's end"))
    rows = _rows(session)
    assert len(rows) == 12 and set(rows.responder) == {"human"}
    assert list(rows.response_key) == list("yn" "yn" "yy" "ny" "nn" "yn")
    # the two participants follow the two rows of the Williams design: opposite orders
    orders = {p: list(dict.fromkeys(g[g.is_practice == "False"].block_name))
              for p, g in rows.groupby("participant")}
    assert sorted(orders.values()) == [["A", "B"], ["B", "A"]]
    assert set(rows.groupby("participant").counterbalance_row.first()) == {"0", "1"}
    assert verify(session).ok


def test_an_invalid_press_is_recorded_and_presented_again(tmp_path, screens):
    protocol = tmp_path / "light.yaml"
    # f1 at 2.2 N: most presses (a median peak of 1.5 N) never reach it: invalid
    protocol.write_text("""name: light
seed: 3
participants: {count: 1}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2, f1_n: 2.2, f2_n: 2.5}
design: {repetitions: 2, repeat_invalid: {max_repeats: 1}}
""")
    out = tmp_path / "out"
    s = screens(_run(protocol, out, "--participant", "human"), tmp_path)
    s.wait(showing(START), "the start screen")
    s.key("Enter")
    s.wait(showing(INSTRUCTIONS), "the instructions")
    s.key("Space")
    (session,) = out.glob("light-*")
    answered = 0
    while True:
        shown = s.wait(lambda h, k=answered: waiting_at(YES_NO, k)(h) or "Thank you" in h,
                       f"question {answered + 1} or the end")
        if "Thank you" in shown:
            break
        s.key("n")
        answered += 1
    _keep("invalid press: participant's screen", shown)
    rows = _rows(session)
    invalid = rows[rows.valid == "False"]
    assert len(invalid) >= 1 and set(invalid["flags"].str.split(";").sum()) >= {"no_f1"}
    repeats = rows[rows.repeat_of != ""]
    assert len(repeats) >= 1
    for _, r in repeats.iterrows():  # later, the same condition, the invalid trial named
        first = rows[rows.trial_index == r.repeat_of].iloc[0]
        assert first.valid == "False" and first.condition == r.condition
        assert int(r.trial_index) > int(r.repeat_of)
    assert len(rows) == 4 + len(repeats) and answered == len(rows)
    done = screens([sys.executable, "-m", "psychoclick", "monitor", str(session), "--once"],
                   tmp_path)
    assert done.exit_code() == 0
    shown = _keep("invalid press: monitor", done.text())
    assert "INVALID (no_f1" in shown and "repeats #" in shown
    s.key("C-e")
    s.wait(showing("every participant is done"), "the hand-over")
    s.key("Enter")
    assert s.exit_code() == 0


def test_a_2ifc_trial_and_its_confidence_rating(tmp_path, screens):
    protocol = tmp_path / "two.yaml"
    protocol.write_text("""name: two
seed: 6
participants: {count: 1}
response: {task: 2ifc, confidence: 1-4}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
design: {repetitions: 2}
""")
    out = tmp_path / "out"
    s = screens(_run(protocol, out, "--participant", "human"), tmp_path)
    s.wait(showing(START), "the start screen")
    s.key("Enter")
    shown = s.wait(showing(INSTRUCTIONS), "the instructions")
    assert "which press held the click: 1 for the first, 2 for the second" in flat(shown)
    s.key("Space")
    shown = _keep("2IFC trial", s.wait(waiting_at(TWO, 0), "the 2IFC question"))
    assert "press 1 of 2 - press the plate" in shown and "press 2 of 2 - press the plate" in shown
    s.key("y")  # not an answer to this question
    s.wait(showing("not an answer: y - please answer 1, 2, u, p or q"), "the refusal")
    s.key("2")
    rating = confidence_question((1, 4))
    s.wait(waiting_at(rating, 0), "the confidence question")
    s.key("7")
    s.wait(showing("not a rating: 7 - please answer 1 to 4, or u"), "the rating's refusal")
    s.key("3")
    # (a refused key is an answered prompt line too: y, 2; then 7, 3)
    s.wait(waiting_at(TWO, 2), "the second trial")
    s.key("1")
    s.wait(waiting_at(rating, 2), "its rating")
    s.key("u")  # take the answer back: the question again
    s.wait(waiting_at(TWO, 3), "the question again")
    s.key("2")
    s.wait(waiting_at(rating, 3), "the rating again")
    _keep("2IFC confidence", s.text())
    s.key("4")
    s.wait(showing("Thank you"), "the end")
    s.key("C-e")
    s.wait(showing("every participant is done"), "the hand-over")
    s.key("Enter")
    assert s.exit_code() == 0
    (session,) = out.glob("two-*")
    rows = _rows(session)
    assert list(rows.response) == ["2", "2"] and list(rows.confidence) == ["3", "4"]
    assert set(rows.stimulus_interval) <= {"1", "2"} and set(rows.reference_condition) == {"C0"}
    for _, r in rows.iterrows():
        assert (r.correct == "True") == (r.response == r.stimulus_interval)
    traces = pd.read_parquet(session / "traces.parquet")
    first = traces[traces.trial_index == 0]
    start = float(rows.second_interval_start_s[0])
    assert (first.t_s < start).any() and (first.t_s >= start).any()  # both presses stored
    assert first.t_s.is_monotonic_increasing
    assert verify(session).ok


TINY = """name: tiny
seed: 5
participants: {count: 1}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
design: {repetitions: 2, practice: [C1]}
"""


def test_a_human_session_resumes_as_a_human_session_from_a_screen_saying_where(tmp_path,
                                                                               screens):
    """The reproducer: stopped, then resumed with the line psychoclick prints (no
    --participant human): the rest is asked of a person, from a screen that says where."""
    protocol = tmp_path / "tiny.yaml"
    protocol.write_text(TINY)
    out = tmp_path / "out"
    # wide enough for the resume line (the session's path) on one line, to read it back
    s = screens(_run(protocol, out, "--participant", "human"), tmp_path, width=250)
    s.wait(showing(START), "the start screen")
    s.key("Enter")
    s.wait(showing(INSTRUCTIONS), "the instructions")
    s.key("Space")
    _answer(s, "Y")
    s.wait(showing("The practice is over.", INSTRUCTIONS), "the main instructions")
    s.key("Space")
    _answer(s, "n")
    # (each key at a question leaves its line: n, then u, p, N below)
    s.wait(waiting_at(YES_NO, 1), "the third trial")
    s.key("u")  # undo: the second trial is asked again (its press presented again)
    s.wait(waiting_at(YES_NO, 2), "trial 2 again")
    s.key("p")
    s.wait(showing("paused - press a key to continue"), "the pause")
    s.key("Space")
    s.wait(waiting_at(YES_NO, 3), "trial 2 after the pause")
    s.key("C-e")  # the experimenter looks at where the session is
    shown = _keep("experimenter's view at a question",
                  s.wait(showing("[Enter] back to the question"), "the experimenter's view"))
    # trial 2 was taken back: P01 is at trial 2 again, with the practice trial recorded
    assert "[experimenter] trial 2/5 of P01 - 1 recorded (1 practice), 0 invalid" in flat(shown)
    s.key("Enter")
    s.wait(waiting_at(YES_NO, 3), "back at the question")
    s.key("N")
    s.wait(waiting_at(YES_NO, 4), "the third trial")
    s.key("C-c")
    assert s.exit_code() == 130
    shown = s.text()
    resume_line = next(line for line in shown.splitlines() if "psychoclick run --resume" in line)
    (session,) = out.glob("tiny-*")
    assert json.loads((session / "session.json").read_text())["status"] == "aborted"
    before = _rows(session)
    assert list(before.response_key) == ["Y", "N"]
    s.close()

    # the line psychoclick printed, as typed: no --participant
    argv = resume_line.split()
    again = screens([sys.executable, "-m", "psychoclick", *argv[1:], "--no-rerun"], tmp_path)
    shown = _keep("resume screen", again.wait(showing(START), "the resume screen"))
    assert "resumes at P01, trial 3 of 5" in flat(shown)
    assert "resuming: 2 trial(s) recorded" in flat(shown)
    again.key("Enter")
    shown = again.wait(showing(INSTRUCTIONS), "the instructions again")
    assert "We go on where we stopped." in flat(shown)
    again.key("Space")
    _answer(again, "yny")
    again.wait(showing("Thank you"), "the end")
    again.key("C-e")
    again.wait(showing("every participant is done"), "the hand-over")
    again.key("Enter")
    assert again.exit_code() == 0
    after = _rows(session)
    assert after.iloc[:2].equals(before)
    assert list(after.response_key) == ["Y", "N", "y", "n", "y"]
    assert set(after.responder) == {"human"} and (after.p_yes == "").all()
    meta = json.loads((session / "session.json").read_text())
    assert meta["status"] == "complete" and meta["responder"] == "human"
    assert verify(session).ok
