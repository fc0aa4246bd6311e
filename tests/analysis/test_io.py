"""Loading session directories and bare trials.csv files."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from analysis.errors import ReportError, ReportWarning
from analysis.io import (
    CATCH_DEFAULT,
    CATCH_FROM_COLUMN,
    CATCH_FROM_PROTOCOL,
    load_sessions,
)
from analysis.synthetic import session_rows, write_session


def _write_csv(directory: Path, text: str) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "trials.csv").write_text(text, encoding="utf-8")
    return directory


def test_minimal_trials_csv_uses_c0_as_catch(tmp_path: Path) -> None:
    directory = _write_csv(
        tmp_path / "external",
        "participant,condition,response\nA,C0,no\nA,C0,yes\nA,C1,yes\nB,C1,No \n",
    )
    data = load_sessions([directory])
    assert data.conditions == ("C0", "C1")
    assert data.catch_conditions == ("C0",)
    assert data.sources[0].catch_sources == (CATCH_DEFAULT,)
    assert list(data.trials["success"]) == [True, False, True, False]
    assert list(data.trials["repetition"]) == [0, 1, 0, 0]
    assert set(data.trials["session"]) == {"external"}


def test_a_trials_csv_path_is_accepted_too(tmp_path: Path) -> None:
    directory = _write_csv(tmp_path / "d", "participant,condition,response\nA,C1,yes\n")
    assert len(load_sessions([directory / "trials.csv"]).trials) == 1


def test_practice_rows_are_excluded_and_counted(tmp_path: Path) -> None:
    trials = session_rows(participants=["P01", "P02"], repetitions=2, practice=3)
    data = load_sessions([write_session(tmp_path / "s", trials)])
    assert data.n_practice == 6
    assert len(data.trials) == 2 * 2 * 3
    source = data.sources[0]
    assert source.protocol_name == "paper-table1"
    assert source.session_json is not None and source.session_json["status"] == "complete"
    assert data.reference is not None and data.reference.table["C1"]["mean_pct"] == 95


def test_catch_precedence_column_then_protocol_then_c0(tmp_path: Path) -> None:
    # The is_catch column decides where it has a value; the protocol where it is empty.
    directory = _write_csv(
        tmp_path / "s",
        "participant,condition,response,is_catch\nA,N,no,true\nA,S,yes,\nA,C0,no,\n",
    )
    (directory / "protocol.yaml").write_text(
        "conditions:\n  S: {catch: false}\n  N: {catch: false}\n", encoding="utf-8"
    )
    data = load_sessions([directory])
    assert data.catch_conditions == ("N", "C0")
    assert data.conditions == ("S", "N", "C0")  # protocol order, then the rest
    assert data.sources[0].catch_sources == (CATCH_FROM_COLUMN, CATCH_FROM_PROTOCOL, CATCH_DEFAULT)


def test_unreadable_responses_are_dropped_with_a_counting_warning(tmp_path: Path) -> None:
    directory = _write_csv(
        tmp_path / "s",
        "participant,condition,response\nA,C1,yes\nA,C1,\nA,C1,maybe\nA,C0,no\n,C1,yes\n",
    )
    with pytest.warns(ReportWarning) as caught:
        data = load_sessions([directory])
    messages = [str(w.message) for w in caught]
    assert any("dropped 1 trial(s) without a participant or condition" in m for m in messages)
    assert any(
        "dropped 2 of 4 analysed trial(s) with an unreadable or missing" in m for m in messages
    )
    assert data.n_unreadable_response == 2
    assert data.n_missing_id == 1
    assert len(data.trials) == 2


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (None, r"trials\.csv: file not found"),
        ("", r"trials\.csv: file is empty"),
        ("participant,condition,response\n", r"trials\.csv: has a header but no trial rows"),
        ("participant,response\nA,yes\n", r"missing required column\(s\) condition"),
        (
            "participant,condition,response,is_practice\nA,C1,yes,sometimes\n",
            r"'is_practice' must be true or false \(got 'sometimes' on line 2\)",
        ),
        (
            "participant,condition,response,is_catch\nA,C1,yes,true\nA,C1,yes,false\n",
            r"condition 'C1' mixes catch and stimulus trials",
        ),
    ],
)
def test_bad_input_raises_a_report_error_naming_the_file(
    tmp_path: Path, text: str | None, message: str
) -> None:
    directory = tmp_path / "bad"
    directory.mkdir()
    if text is not None:
        (directory / "trials.csv").write_text(text, encoding="utf-8")
    with pytest.raises(ReportError, match=message) as error:
        load_sessions([directory])
    assert str(directory) in str(error.value)


def test_missing_directory_and_no_directory(tmp_path: Path) -> None:
    with pytest.raises(ReportError, match="does not exist"):
        load_sessions([tmp_path / "nowhere"])
    with pytest.raises(ReportError, match="no session directory"):
        load_sessions([])


def test_all_practice_is_an_error(tmp_path: Path) -> None:
    directory = _write_csv(
        tmp_path / "s", "participant,condition,response,is_practice\nA,C1,yes,True\n"
    )
    with pytest.warns(ReportWarning, match="no analysable trials in this source"):
        with pytest.raises(ReportError, match="no analysable trials"):
            load_sessions([directory])


def test_bad_reference_block_is_an_error(tmp_path: Path) -> None:
    directory = _write_csv(tmp_path / "s", "participant,condition,response\nA,C1,yes\n")
    (directory / "protocol.yaml").write_text(
        "reference:\n  table:\n    C1: {median: 30}\n", encoding="utf-8"
    )
    with pytest.raises(ReportError, match=r"protocol\.yaml:3: 'reference\.table\.C1\.median'"):
        load_sessions([directory])


def test_sessions_are_pooled_by_participant_id(tmp_path: Path) -> None:
    day1 = write_session(
        tmp_path / "day1", session_rows(participants=["P01"], repetitions=2, seed=1)
    )
    day2 = write_session(
        tmp_path / "day2", session_rows(participants=["P01"], repetitions=3, seed=2)
    )
    data = load_sessions([day1, day2])
    assert data.participants == ("P01",)
    per_condition = data.trials.groupby("condition")["repetition"].agg(["max", "size"])
    assert (per_condition["size"] == 5).all() and (per_condition["max"] == 4).all()
    assert [s.n_analysed for s in data.sources] == [6, 9]
    assert list(pd.unique(data.trials["source"])) == [0, 1]


def test_ids_are_read_as_text(tmp_path: Path) -> None:
    directory = _write_csv(tmp_path / "s", "participant,condition,response\n007,1,yes\n7,1,no\n")
    data = load_sessions([directory])
    assert set(data.participants) == {"007", "7"}
    assert data.conditions == ("1",)


def test_a_row_cut_short_counts_as_a_missing_response(tmp_path: Path) -> None:
    # The runner appends and flushes each trial: a crash can leave a partial last line.
    directory = _write_csv(tmp_path / "s", "participant,condition,response\nA,C1,yes\nA,C1\n")
    with pytest.warns(ReportWarning, match="dropped 1 of 2"):
        data = load_sessions([directory])
    assert len(data.trials) == 1
