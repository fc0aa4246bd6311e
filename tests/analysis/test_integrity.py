"""Nothing is counted twice, a complete session that does not verify is said so, and every
bad input ends in one line (exit 1, or 2 for a bad option) without a traceback and without
writing anything (issue 13, items 9 and the report cases of 8, 12 and 13)."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from support import HANG_S

from analysis import integrity, io
from analysis.cli import main
from analysis.errors import ReportError, ReportWarning
from analysis.integrity import session_problems
from analysis.io import load_sessions
from analysis.report import MAX_BOOTSTRAP, report
from analysis.synthetic import session_rows, write_session
from analysis.text import LIMIT, cut, shown

ROOT = Path(__file__).resolve().parents[2]
BOOTSTRAP = "20"
HUGE = "x" * 5_000_000


@pytest.fixture
def session(tmp_path: Path) -> Path:
    return write_session(tmp_path / "s1", session_rows(participants=["P01", "P02"], seed=1))


def _fails_in_one_line(capsys: pytest.CaptureFixture[str], argv: list[str], code: int = 1) -> str:
    """Run the CLI; it must exit with ``code`` and say why on one line of stderr."""
    assert main(argv) == code
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and captured.out == ""
    lines = captured.err.strip().splitlines()
    if code == 1:
        assert len(lines) == 1, captured.err
    # a usage error is argparse's usage block, then the one error line
    assert [line for line in lines if "error:" in line] == [lines[-1]]
    assert lines[-1].startswith("psychoclick report: error: ")
    return lines[-1]


def _one_warning(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """Run the CLI; the report is written and one warning line says what is wrong."""
    assert main([*argv, "--bootstrap", BOOTSTRAP, "--format", "md"]) == 0
    err = capsys.readouterr().err
    warnings = [line for line in err.splitlines() if line.startswith("psychoclick report: warning")]
    assert len(warnings) == 1 and err.strip() == warnings[0], err
    return warnings[0]


def _append(path: Path, text: str) -> None:
    with path.open("a", encoding="utf-8") as handle:
        handle.write(text)


# ------------------------------------------------------------------ counted twice


def test_duplicate_trial_rows_are_refused_saying_how_many_and_which(
    session: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = (session / "trials.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    _append(session / "trials.csv", "".join(lines[5:10]))  # data rows 4-8 again
    line = _fails_in_one_line(capsys, [str(session)])
    assert "5 duplicate trial row(s)" in line
    assert "('s1', 'P01', '4') on " in line and "line 66" in line  # the first repeat
    assert "and 2 more" in line  # the first three are named
    assert not (session / "report").exists()


def test_a_copied_session_pooled_with_its_original_is_refused(
    session: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Same rows (the session column names the original), one row changed: not byte-identical.
    copy = tmp_path / "copy"
    copy.mkdir()
    rows = pd.read_csv(session / "trials.csv", dtype=str, keep_default_na=False)
    rows.loc[len(rows) - 1, "response"] = "no" if rows["response"].iloc[-1] == "yes" else "yes"
    rows.to_csv(copy / "trials.csv", index=False)
    line = _fails_in_one_line(capsys, [str(session), str(copy), "--out", str(tmp_path / "r")])
    assert f"{len(rows)} duplicate trial row(s)" in line and str(copy / "trials.csv") in line
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("spelling", ["same", "slash", "symlink", "file"])
def test_the_same_session_twice_is_refused(
    session: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], spelling: str
) -> None:
    link = tmp_path / "link"
    link.symlink_to(session, target_is_directory=True)
    second = {"same": str(session), "slash": f"{session}/", "symlink": str(link),
              "file": str(session / "trials.csv")}[spelling]
    line = _fails_in_one_line(capsys, [str(session), second])
    assert "given twice" in line or "are the same session" in line
    assert "pass each session once" in line
    assert not (session / "report").exists()


def test_identical_trials_csv_in_two_directories_is_refused(tmp_path: Path) -> None:
    # No trial_index to compare (data from elsewhere): the bytes are.
    text = "participant,condition,response\nA,C0,no\nA,C1,yes\n"
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "trials.csv").write_text(text, encoding="utf-8")
    with pytest.raises(ReportError, match=r"are identical \(sha256 [0-9a-f]{12}\.\.\.\)"):
        load_sessions([tmp_path / "a", tmp_path / "b"])


def test_distinct_sessions_of_one_participant_still_pool(tmp_path: Path) -> None:
    day1 = write_session(tmp_path / "day1", session_rows(participants=["P01"], seed=1))
    day2 = write_session(tmp_path / "day2", session_rows(participants=["P01"], seed=2))
    data = load_sessions([day1, day2])
    assert set(data.trials["session"]) == {"day1", "day2"}
    assert all(s.problems == () for s in data.sources)


# --------------------------------------------------------- complete but not verified


def test_a_complete_session_verifies(session: Path) -> None:
    (source,) = load_sessions([session]).sources
    assert source.problems == ()


def test_fewer_rows_than_planned_is_a_warning(
    session: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = (session / "trials.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    (session / "trials.csv").write_text("".join(lines[:-2]), encoding="utf-8")
    line = _one_warning(capsys, [str(session)])
    planned = len(lines) - 1
    assert "does not verify" in line and "session.json says 'complete'" in line
    assert f"trials.csv has {planned - 2} complete row(s) of {planned} planned" in line
    assert (session / "report" / "report.md").is_file()


def test_a_torn_last_line_is_a_warning(session: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = (session / "trials.csv").read_text(encoding="utf-8")
    (session / "trials.csv").write_text(text[:-5], encoding="utf-8")  # cut inside the last row
    line = _one_warning(capsys, [str(session)])
    assert "the last line of trials.csv is torn" in line
    assert "complete row(s) of" in line  # the torn row is not a complete one


def test_missing_or_cut_traces_are_a_warning(
    session: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    traces = session / "traces.parquet"
    traces.write_bytes(traces.read_bytes()[:-10])
    assert "traces.parquet is not a whole Parquet file" in _one_warning(capsys, [str(session)])
    traces.unlink()
    assert "traces.parquet is missing" in _one_warning(capsys, [str(session)])


def test_the_warning_is_a_report_warning_and_in_stats_json(session: Path) -> None:
    (session / "traces.parquet").unlink()
    with pytest.warns(ReportWarning, match=r"does not verify: traces\.parquet is missing"):
        result = report([session], bootstrap=int(BOOTSTRAP), formats=("md",))
    (source,) = result.stats["provenance"]
    assert source["verification_problems"] == ["traces.parquet is missing"]
    assert any("does not verify" in note for note in result.stats["notes"])


def test_only_a_complete_session_promises_its_rows(session: Path) -> None:
    trials = session / "trials.csv"
    meta = {"seed": 0, "status": "complete", "n_trials_planned": 999}
    assert session_problems(meta, trials, n_rows=5, trials_sha256="") == [
        "trials.csv has 5 complete row(s) of 999 planned"
    ]
    for other in ({"status": "aborted", "n_trials_planned": 999}, None):
        assert session_problems(other, trials, n_rows=5, trials_sha256="") == []
    # an adaptive design plans no count
    adaptive = {"status": "complete", "n_trials_planned": None}
    assert session_problems(adaptive, trials, n_rows=5, trials_sha256="") == []
    recorded = {"status": "complete", "files": {"trials.csv": "0" * 64}}
    assert session_problems(recorded, trials, n_rows=5, trials_sha256="1" * 64) == [
        "trials.csv is not the file session.json's sha256 describes (changed after the "
        "session ended)"
    ]


# ------------------------------------------------------------------------ responses


def test_responses_in_every_documented_spelling(tmp_path: Path) -> None:
    spellings = {"yes": ["yes", "YES", "y", "Y", "1", "true", "True"],
                 "no": ["no", "No", "n", "N", "0", "false", "FALSE"]}
    rows = [("A", "C1", s) for s in spellings["yes"]] + [("A", "C0", s) for s in spellings["no"]]
    directory = tmp_path / "spelled"
    directory.mkdir()
    pd.DataFrame(rows, columns=["participant", "condition", "response"]).to_csv(
        directory / "trials.csv", index=False
    )
    data = load_sessions([directory])
    assert data.n_unreadable_response == 0
    assert list(data.trials["response_yes"]) == [True] * 7 + [False] * 7
    assert data.trials["success"].all()


def test_the_spellings_are_documented() -> None:
    doc = (ROOT / "docs" / "data-format.md").read_text(encoding="utf-8")
    trials_section = doc.split("## `trials.csv`", 1)[1].split("\n## ", 1)[0]
    assert "y/n, 1/0 or true/false" in trials_section
    assert "y/n, 1/0 or true/false" in " ".join((io.__doc__ or "").split())
    assert io.YES_RESPONSES == {"yes", "y", "1", "true"}
    assert io.NO_RESPONSES == {"no", "n", "0", "false"}


# -------------------------------------------------------------------- long values


def test_text_is_cut_to_one_short_line() -> None:
    assert cut("short") == "short" and shown("yes") == "'yes'"
    assert len(cut(HUGE)) == LIMIT and cut(HUGE).endswith("...")
    assert len(shown(HUGE)) == LIMIT and shown(HUGE).startswith("'xxx")
    assert shown(HUGE).endswith("...")
    assert cut("two\nlines") == "two lines" and "\n" not in shown("a\nb")


def test_a_huge_response_is_not_echoed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    directory = tmp_path / "big"
    directory.mkdir()
    (directory / "trials.csv").write_text(
        f"participant,condition,response\nA,C0,no\nA,C1,{HUGE}\nA,C1,yes\n", encoding="utf-8"
    )
    line = _one_warning(capsys, [str(directory)])
    assert "dropped 1 of 3" in line and "..." in line and len(line) < 400


@pytest.mark.parametrize("column", ["is_practice", "condition"])
def test_a_huge_value_in_an_error_is_cut(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], column: str
) -> None:
    directory = tmp_path / "big"
    directory.mkdir()
    if column == "is_practice":
        text = f"participant,condition,response,is_practice\nA,C1,yes,{HUGE}\n"
    else:  # a condition both catch and not catch, named by a 5 MB cell
        text = f"participant,condition,response,is_catch\nA,{HUGE},yes,true\nA,{HUGE},no,false\n"
    (directory / "trials.csv").write_text(text, encoding="utf-8")
    line = _fails_in_one_line(capsys, [str(directory)])
    assert "..." in line and len(line) < 400


# -------------------------------------------------------------------- the options


@pytest.mark.parametrize(
    "option",
    [
        ["--bootstrap", "100000000"],
        ["--bootstrap", "0"],
        ["--bootstrap", "many"],
        ["--seed", "-1"],
        ["--seed", "1.5"],
    ],
)
def test_out_of_range_options_are_usage_errors(
    session: Path, capsys: pytest.CaptureFixture[str], option: list[str]
) -> None:
    line = _fails_in_one_line(capsys, [str(session), *option], code=2)
    assert f"argument {option[0]}" in line
    assert not (session / "report").exists()


def test_the_function_checks_the_same_bounds(session: Path) -> None:
    with pytest.raises(ReportError, match=f"from 1 to {MAX_BOOTSTRAP}"):
        report([session], bootstrap=MAX_BOOTSTRAP + 1)
    with pytest.raises(ReportError, match="'seed' must be a non-negative integer"):
        report([session], seed=-1)
    assert not (session / "report").exists()


def test_usage_errors_in_a_real_process_end_in_one_line(session: Path) -> None:
    # Parsing imports nothing heavy: these return at once.
    for option in (["--seed", "-1"], ["--bootstrap", "100000000"]):
        out = subprocess.run(
            [sys.executable, "-m", "analysis", str(session), *option],
            capture_output=True, text=True, cwd=ROOT, timeout=HANG_S,
        )
        assert out.returncode == 2 and "Traceback" not in out.stderr
        assert out.stderr.strip().splitlines()[-1].startswith("psychoclick report: error: ")
    assert not (session / "report").exists()


def test_out_pointing_at_a_file(
    session: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "notes.txt"
    target.write_text("mine\n", encoding="utf-8")
    line = _fails_in_one_line(capsys, [str(session), "--out", str(target)])
    assert str(target) in line and "not a directory" in line
    assert target.read_text(encoding="utf-8") == "mine\n"
    line = _fails_in_one_line(capsys, [str(session), "--out", str(target / "below")])
    assert "cannot create the report directory" in line
    assert target.read_text(encoding="utf-8") == "mine\n"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"\x00\xffgarbage{", "not a readable JSON file"),
        (b"{not json", "not a readable JSON file"),
        (b"", "not a readable JSON file"),
        (b"[1, 2]", "must hold a JSON object (got list)"),
        (b'{"status": "complete"}', "has no 'seed'"),
        (b'{"seed": -3, "status": "complete"}', "'seed' must be a non-negative integer"),
        (b'{"seed": "' + HUGE.encode() + b'"}', "more than the 1048576 this file may hold"),
        (b"[" * 100_000, "not a readable JSON file"),
    ],
)
def test_a_bad_session_json(
    session: Path, capsys: pytest.CaptureFixture[str], content: bytes, message: str
) -> None:
    (session / "session.json").write_bytes(content)
    line = _fails_in_one_line(capsys, [str(session)])
    assert message in line and str(session / "session.json") in line and len(line) < 400
    assert not (session / "report").exists()


# ------------------------------------------------------------- analysis and psychoclick


#: what analysis/ may import of psychoclick: the base layer that reads a session's record
#: (untrusted files, the format, the protocol's facts), the adaptive procedures that replay
#: its trials, and its errors; nothing that simulates or runs
BASE = ("psychoclick.record", "psychoclick.adaptive", "psychoclick.errors")


def test_analysis_imports_only_psychoclicks_base_layer() -> None:
    for path in sorted((ROOT / "analysis").glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            upward = [n for n in names if n.split(".")[0] == "psychoclick"
                      and not n.startswith(BASE)]
            assert not upward, (path, upward)


def test_the_copied_names_are_psychoclicks() -> None:
    from psychoclick.record import format as fmt

    assert io.PROTOCOL_FILE == fmt.PROTOCOL_FILE
    assert io.SESSION_FILE == fmt.SESSION_FILE
    assert integrity.TRIALS_FILE == fmt.TRIALS_FILE
    assert integrity.TRACES_FILE == fmt.TRACES_FILE
    assert integrity.COMPLETE in fmt.SESSION_STATUSES
    assert set(integrity.TRIAL_KEY) <= set(fmt.TRIAL_COLUMN_NAMES)


def test_the_same_session_run_twice_is_refused_naming_both(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 24, item 5: a second run with the session's seed repeats its presses (the same
    trial seeds) under another session name; pooling them is refused in one line, whatever
    the names, unless asked for."""
    rows = session_rows(participants=["P01", "P02"], seed=1)
    first = write_session(tmp_path / "run1", rows)
    second = write_session(tmp_path / "run2", rows)
    assert (first / "trials.csv").read_bytes() != (second / "trials.csv").read_bytes()
    line = _fails_in_one_line(capsys, [str(first), str(second)])
    assert "run1" in line and "run2" in line and "trial seed(s)" in line
    assert "--allow-repeated-seeds" in line
    out = tmp_path / "out"
    assert main([str(first), str(second), "--allow-repeated-seeds", "--bootstrap", BOOTSTRAP,
                 "--format", "md", "--out", str(out)]) == 0
    notes = json.loads((out / "stats.json").read_text())["notes"]
    assert any("--allow-repeated-seeds" in note for note in notes)


def test_sessions_with_other_seeds_pool(tmp_path: Path) -> None:
    first = write_session(tmp_path / "a", session_rows(participants=["P01"], seed=1))
    second = write_session(tmp_path / "b", session_rows(participants=["P02"], seed=2))
    assert len(load_sessions([first, second]).participants) == 2
