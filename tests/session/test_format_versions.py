"""Sessions of every older data format (tests/fixtures/sessions, kept as written) read,
verify, report, export and replay (issue 27 item 5); docs/data-format.md lists every
version."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from psychoclick.cli.main import main
from psychoclick.record.format import FORMAT_COLUMNS, FORMAT_VERSION
from psychoclick.session.verify import verify

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "tests" / "fixtures" / "sessions"
OLDER = {v: next((FIXTURES / f"format-{v}").iterdir()) for v in range(1, FORMAT_VERSION)}


def test_every_version_is_documented_and_has_a_fixture():
    doc = (ROOT / "docs" / "data-format.md").read_text()
    table = doc[doc.index("## Format versions"):]
    assert [int(v) for v in re.findall(r"^\| (\d+) \|", table, flags=re.M)] == \
        list(range(1, FORMAT_VERSION + 1))
    assert set(OLDER) == set(range(1, FORMAT_VERSION)) == set(FORMAT_COLUMNS) - {FORMAT_VERSION}


@pytest.mark.parametrize("version", sorted(OLDER))
def test_an_older_session_verifies_and_says_its_format(version):
    check = verify(OLDER[version])
    assert check.ok, check.problems
    assert check.format_version == version
    assert any("before the record's hash chain" in n for n in check.notes)


@pytest.mark.parametrize("version", sorted(OLDER))
def test_an_older_session_reports_exports_and_replays(version, tmp_path, capsys):
    session = OLDER[version]
    assert main(["report", str(session), "--out", str(tmp_path / "report"),
                 "--format", "md", "--bootstrap", "50"]) == 0
    assert (tmp_path / "report" / "stats.json").is_file()
    assert main(["export", str(session), "--out", str(tmp_path / "bids")]) == 0
    assert main(["export", str(session), "--format", "psychopy",
                 "--out", str(tmp_path / "psychopy")]) == 0
    assert main(["replay", str(session), "--save", str(tmp_path / "replay.rrd")]) == 0
    assert (tmp_path / "replay.rrd").stat().st_size > 0


@pytest.mark.parametrize("version", sorted(OLDER))
def test_an_older_session_cannot_be_resumed_and_is_left_as_it_was(version, tmp_path):
    import shutil

    session = shutil.copytree(OLDER[version], tmp_path / "s")
    def files():  # the lock file holds the pid of its last writer
        return {p.name: p.read_bytes() for p in session.iterdir() if p.is_file()
                and p.name != ".lock"}

    before = files()
    assert main(["run", "--resume", str(session)]) == 1
    assert files() == before
