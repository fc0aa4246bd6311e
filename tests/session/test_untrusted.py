"""A record that certifies only what happened (issue 23), tried as a careless or a hostile
user would: every edit of a complete session is refused by ``verify`` and never blessed by
``--resume``; links and special files in a session are refused, never followed, never a
hang; nothing outside the session is touched. Counted in the fuzz table ("tamper after
complete", "links and special files").

Commands run in this process through the command line's ``main`` (a subprocess per case
would cost the suite minutes of start-ups); SIGALRM turns a hang into a counted failure far
from normal run times (each case takes well under a second).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import shutil
import signal
import stat
from collections.abc import Callable
from pathlib import Path

import pytest
from support import FUZZ, HANG_S

from psychoclick.cli.main import main
from psychoclick.session.runner import run_session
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
#: a hang guard, far above a case's normal time (well under a second; a minute on a loaded
#: machine that compiles the simulation first)
DEADLINE_S = HANG_S


class Hang(Exception):
    pass


@contextlib.contextmanager
def deadline(seconds: int = DEADLINE_S):
    def alarm(signum, frame):
        raise Hang(f"no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def cli(*args) -> tuple[int | None, str, str]:
    """(exit code, stdout, stderr) of ``psychoclick ARGS`` run in this process; the exit
    code is None for a hang, and stderr holds "Traceback" for an unexpected exception."""
    out, err = io.StringIO(), io.StringIO()
    try:
        with deadline(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([str(a) for a in args])
    except Hang:
        return None, out.getvalue(), err.getvalue()
    except Exception as exc:  # noqa: BLE001 - counted as a traceback
        return 1, out.getvalue(), err.getvalue() + f"\nTraceback: {type(exc).__name__}: {exc}"
    return code, out.getvalue(), err.getvalue()


def one_line_each(stderr: str) -> bool:
    """Every line names the session or the command: no traceback, no bare message."""
    return "Traceback" not in stderr and all(
        line.startswith(("psychoclick", "/", "tmp", "resuming")) or ": " in line
        for line in stderr.strip().splitlines())


def digest_tree(root: Path) -> dict[str, str]:
    """Every file under ``root`` (links as their target text) -> its sha256."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in filenames + [d for d in dirnames if os.path.islink(os.path.join(dirpath, d))]:
            p = Path(dirpath) / name
            if p.is_symlink():
                out[str(p.relative_to(root))] = "link:" + os.readlink(p)
            elif p.is_file():
                out[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    """A complete session (with its recording) and an aborted one, to copy per case."""
    tmp = tmp_path_factory.mktemp("untrusted")
    protocol = tmp / "small.yaml"
    protocol.write_text(SMALL)
    complete = run_session(protocol, out=tmp / "complete", recording=RerunRecording(), progress=False).path
    seen = {"n": 0}

    def stop(i, n):
        seen["n"] += 1
        if seen["n"] == 8:
            raise KeyboardInterrupt

    aborted = run_session(protocol, out=tmp / "aborted", progress=False,
                          on_trial=stop).path
    return {"complete": complete, "aborted": aborted}


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, symlinks=True)
    return dst


# ---------------------------------------------------------------- tamper after complete


def _rows(s: Path) -> list[str]:
    return (s / "trials.csv").read_text().splitlines(keepends=True)


def _set_rows(s: Path, rows: list[str]) -> None:
    (s / "trials.csv").write_text("".join(rows))


def _edit_cell(column: str, row: int, value: str) -> Callable[[Path], None]:
    """Row ``row``'s ``column`` set to ``value`` (a boolean: toggled, if it held it)."""
    def edit(s: Path) -> None:
        import csv

        lines = _rows(s)
        header = next(csv.reader([lines[0]]))
        cells = next(csv.reader([lines[row]]))
        i = header.index(column)
        toggled = {"True": "False", "False": "True"}
        cells[i] = toggled[value] if cells[i] == value and value in toggled else value
        assert next(csv.reader([lines[row]]))[i] != cells[i], (column, value)
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(cells)
        lines[row] = buf.getvalue()
        _set_rows(s, lines)

    return edit


def _flip_response(s: Path) -> None:
    lines = _rows(s)
    line = lines[5]
    lines[5] = (line.replace(",yes,", ",no,", 1) if ",yes," in line
                else line.replace(",no,", ",yes,", 1))
    _set_rows(s, lines)


def _meta_edit(change: Callable[[dict], None]) -> Callable[[Path], None]:
    def edit(s: Path) -> None:
        meta = json.loads((s / "session.json").read_text())
        change(meta)
        (s / "session.json").write_text(json.dumps(meta, indent=2))

    return edit


def _rechain_from(row: int) -> Callable[[Path], None]:
    """A row edited and every later hash recomputed with the published algorithm, but
    session.json left alone: its recorded head gives it away."""
    def edit(s: Path) -> None:
        from psychoclick.record import chain

        _flip_response(s)
        lines = _rows(s)
        head = chain.genesis(lines[0].encode())
        out = [lines[0]]
        for line in lines[1:]:
            body = line.encode()[:-(chain.HASH_CHARS + 1)]
            sealed, head = chain.sealed_line(head, body)
            out.append(sealed.decode())
        _set_rows(s, out)

    return edit


def _flip_byte(name: str, at: float = 0.5) -> Callable[[Path], None]:
    def edit(s: Path) -> None:
        data = bytearray((s / name).read_bytes())
        data[int(len(data) * at)] ^= 0x01
        (s / name).write_bytes(bytes(data))

    return edit


def _truncate(name: str, keep: float) -> Callable[[Path], None]:
    def edit(s: Path) -> None:
        data = (s / name).read_bytes()
        (s / name).write_bytes(data[:int(len(data) * keep)])

    return edit


def _protocol_edit(old: str, new: str) -> Callable[[Path], None]:
    def edit(s: Path) -> None:
        text = (s / "protocol.yaml").read_text()
        assert old in text
        (s / "protocol.yaml").write_text(text.replace(old, new, 1))

    return edit


#: (name, edit): each changes what the session recorded; verify must fail and a resume
#: must not make it pass
TAMPER: list[tuple[str, Callable[[Path], None]]] = [
    ("trials-flip-a-response", _flip_response),
    ("trials-peak-force", _edit_cell("peak_force_n", 3, "9.99")),
    ("trials-correct", _edit_cell("correct", 4, "False")),
    ("trials-seed", _edit_cell("seed", 2, "12345")),
    ("trials-condition", _edit_cell("condition", 6, "C9")),
    ("trials-participant", _edit_cell("participant", 6, "P03")),
    ("trials-responder", _edit_cell("responder", 2, "human")),
    ("trials-session-name", _edit_cell("session", 2, "other-session")),
    ("trials-p-yes", _edit_cell("p_yes", 7, "0.5")),
    ("trials-wall-time", _edit_cell("wall_time_utc", 7, "2000-01-01T00:00:00.000000Z")),
    ("trials-hash-cell", _edit_cell("row_sha256", 7, "0" * 64)),
    ("trials-delete-a-row", lambda s: _set_rows(s, _rows(s)[:4] + _rows(s)[5:])),
    ("trials-delete-the-last-row", lambda s: _set_rows(s, _rows(s)[:-1])),
    ("trials-delete-every-row", lambda s: _set_rows(s, _rows(s)[:1])),
    ("trials-duplicate-a-row", lambda s: _set_rows(s, _rows(s) + [_rows(s)[3]])),
    ("trials-swap-two-rows", lambda s: _set_rows(s, _rows(s)[:2] + [_rows(s)[3], _rows(s)[2]]
                                                 + _rows(s)[4:])),
    ("trials-header", lambda s: _set_rows(s, [_rows(s)[0].replace("response,", "answer,", 1)]
                                          + _rows(s)[1:])),
    ("trials-torn-last-line", _truncate("trials.csv", 0.995)),
    ("trials-crlf", lambda s: (s / "trials.csv").write_bytes(
        (s / "trials.csv").read_bytes().replace(b"\n", b"\r\n"))),
    ("trials-rechained-after-an-edit", _rechain_from(5)),
    ("trials-emptied", lambda s: (s / "trials.csv").write_text("")),
    ("trials-0xff-byte", lambda s: (s / "trials.csv").write_bytes(
        (s / "trials.csv").read_bytes()[:200] + b"\xff" + (s / "trials.csv").read_bytes()[201:])),
    ("meta-seed", _meta_edit(lambda m: m.update(seed=m["seed"] + 1))),
    ("meta-files-removed", _meta_edit(lambda m: m.pop("files"))),
    ("meta-files-a-list", _meta_edit(lambda m: m.update(files=["trials.csv"]))),
    ("meta-files-without-traces", _meta_edit(lambda m: m["files"].pop("traces.parquet"))),
    ("meta-files-outside", _meta_edit(lambda m: m["files"].update({"../x": "0" * 64}))),
    ("meta-trials-hash", _meta_edit(lambda m: m["files"].update({"trials.csv": "0" * 64}))),
    ("meta-protocol-hash", _meta_edit(lambda m: m.update(protocol_sha256="0" * 64))),
    ("meta-responder", _meta_edit(lambda m: m.update(responder="human"))),
    ("meta-participants-fewer", _meta_edit(lambda m: m.update(participant_ids=["P01"]))),
    ("meta-participants-stranger", _meta_edit(lambda m: m.update(
        participant_ids=[*m["participant_ids"], "P99"]))),
    ("meta-planned", _meta_edit(lambda m: m.update(n_trials_planned=m["n_trials_planned"] + 1))),
    ("meta-chain-removed", _meta_edit(lambda m: m.pop("trials_chain"))),
    ("meta-chain-rows", _meta_edit(lambda m: m["trials_chain"].update(rows=3))),
    ("meta-format-version", _meta_edit(lambda m: m.update(format_version=99))),
    ("meta-name", _meta_edit(lambda m: m.update(session="renamed"))),
    ("meta-deep-nesting", lambda s: (s / "session.json").write_text("[" * 100_000 + "]" * 100_000)),
    ("meta-0xff-byte", lambda s: (s / "session.json").write_bytes(b'{"seed": 1\xff}')),
    ("meta-2-MiB", lambda s: (s / "session.json").write_text(
        json.dumps({**json.loads((s / "session.json").read_text()), "pad": "x" * (2 << 20)}))),
    ("protocol-seed", _protocol_edit("seed: 11", "seed: 12")),
    ("protocol-repetitions", _protocol_edit("repetitions: 2", "repetitions: 3")),
    ("protocol-deleted", lambda s: (s / "protocol.yaml").unlink()),
    ("traces-flipped-byte", _flip_byte("traces.parquet")),
    ("traces-truncated", _truncate("traces.parquet", 0.5)),
    ("traces-footer-cut", _truncate("traces.parquet", 0.999)),
]
#: (name, edit): a derived file broken, or the status set back; a resume rebuilds it and
#: the session verifies as it was (the traces from the trials' seeds: the same bytes, so
#: the same sha256), its recorded data unchanged
DERIVED: list[tuple[str, Callable[[Path], None]]] = [
    ("meta-status-running", _meta_edit(lambda m: m.update(status="running"))),
    ("meta-status-aborted", _meta_edit(lambda m: m.update(status="aborted"))),
    ("traces-deleted", lambda s: (s / "traces.parquet").unlink()),
    ("recording-deleted", lambda s: (s / "recording.rrd").unlink()),
    ("recording-flipped-byte", _flip_byte("recording.rrd")),
]


@pytest.mark.parametrize("name,edit", TAMPER, ids=[t[0] for t in TAMPER])
def test_an_edit_of_a_complete_session_is_refused_and_never_blessed(sessions, tmp_path, name,
                                                                    edit):
    session = _copy(sessions["complete"], tmp_path / "s")
    edit(session)
    edited = digest_tree(session)
    code, _, err = cli("verify", session)
    outcome = "hang" if code is None else "traceback" if "Traceback" in err else "one-line error"
    FUZZ.tried("tamper after complete", outcome)
    assert outcome == "one-line error" and code == 1, err
    assert one_line_each(err), err
    assert "psychoclick run --resume" not in err, err  # the advice never blesses an edit
    code, _, err = cli("run", "--resume", session, "--no-rerun")
    assert code == 1 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    after = digest_tree(session)
    changed = {k for k in after if edited.get(k) != after[k]} - {".lock"}
    FUZZ.lost(len(changed), "tamper after complete")
    assert not changed, changed  # a refused resume changes nothing
    blessed = verify(session).ok
    FUZZ.blessed(int(blessed), "tamper after complete")
    assert not blessed


@pytest.mark.parametrize("name,edit", DERIVED, ids=[t[0] for t in DERIVED])
def test_a_derived_file_is_rebuilt_as_it_was(sessions, tmp_path, name, edit):
    original = sessions["complete"]
    session = _copy(original, tmp_path / "s")
    edit(session)
    code, _, err = cli("verify", session)
    FUZZ.tried("tamper after complete", "traceback" if "Traceback" in err else "one-line error")
    # a broken derived file is named, with the resume that mends it; an aborted status
    # is a state a session may be in
    assert (code == 1 and f"psychoclick run --resume {session}" in err) or \
        (code == 0 and name == "meta-status-aborted"), err
    code, _, err = cli("run", "--resume", session)
    assert code == 0, err
    assert verify(session).ok and verify(session).status == "complete"
    for f in ("trials.csv", "traces.parquet"):
        assert (session / f).read_bytes() == (original / f).read_bytes(), f


# ---------------------------------------------------------------- links and special files


@pytest.fixture
def outside(tmp_path) -> Path:
    """A directory outside every session, with files a link could make psychoclick touch."""
    d = tmp_path / "outside"
    d.mkdir()
    for i in range(3):
        (d / f"P01_{i:05d}.arrow").write_bytes(b"precious" * 10)
    (d / "precious.txt").write_text("do not touch\n")
    return d


def _link(target: Path | str) -> Callable[[Path, Path], None]:
    def make(path: Path, outside: Path) -> None:
        path.unlink(missing_ok=True)
        path.symlink_to(target)

    return make


def _link_outside(name: str) -> Callable[[Path, Path], None]:
    def make(path: Path, outside: Path) -> None:
        shutil.copy(path, outside / name) if path.exists() and path.is_file() else None
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
        path.symlink_to(outside / name if (outside / name).exists() else outside / "precious.txt")

    return make


def _fifo(path: Path, outside: Path) -> None:
    if path.exists():
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    os.mkfifo(path)


def _device(path: Path, outside: Path) -> None:
    if os.geteuid() != 0:
        pytest.skip("making a device node needs root")
    if path.exists():
        path.unlink()
    os.mknod(path, 0o644 | stat.S_IFCHR, os.makedev(1, 5))  # /dev/zero


def _directory(path: Path, outside: Path) -> None:
    if path.exists():
        path.unlink()
    path.mkdir()


def _traces_dir_link(path: Path, outside: Path) -> None:
    """traces/ of an aborted session replaced by a link to a directory of other files: a
    resume that empties traces/ of unrecorded parts must not empty that directory."""
    shutil.rmtree(path)
    path.symlink_to(outside, target_is_directory=True)


#: (name, which session, file, how it is replaced)
SPECIAL = [
    ("traces-dir-link", "aborted", "traces", _traces_dir_link),
    ("lock-link", "aborted", ".lock", _link_outside("precious.txt")),
    ("session-json-tmp-link", "aborted", "session.json.tmp", _link_outside("precious.txt")),
    ("trials-link", "aborted", "trials.csv", _link_outside("trials.csv")),
    ("trials-link-complete", "complete", "trials.csv", _link_outside("trials.csv")),
    ("protocol-link", "aborted", "protocol.yaml", _link_outside("protocol.yaml")),
    ("session-json-link", "complete", "session.json", _link_outside("session.json")),
    ("traces-dev-zero-link", "complete", "traces.parquet", _link("/dev/zero")),
    ("traces-link-complete", "complete", "traces.parquet", _link_outside("traces.parquet")),
    ("part-link", "aborted", "traces/P01_00000.arrow", _link_outside("P01_00000.arrow")),
    ("trials-fifo", "aborted", "trials.csv", _fifo),
    ("trials-fifo-complete", "complete", "trials.csv", _fifo),
    ("session-json-fifo", "complete", "session.json", _fifo),
    ("protocol-fifo", "complete", "protocol.yaml", _fifo),
    ("traces-fifo", "complete", "traces.parquet", _fifo),
    ("lock-fifo", "aborted", ".lock", _fifo),
    ("trials-dev-zero", "complete", "trials.csv", _device),
    ("session-json-dev-zero", "aborted", "session.json", _device),
    ("trials-a-directory", "complete", "trials.csv", _directory),
    ("traces-a-directory", "complete", "traces.parquet", _directory),
]


@pytest.mark.parametrize("name,which,file,make", SPECIAL, ids=[s[0] for s in SPECIAL])
def test_links_and_special_files_are_refused_never_followed(sessions, tmp_path, outside, name,
                                                            which, file, make):
    session = _copy(sessions[which], tmp_path / "s")
    make(session / file, outside)
    before = digest_tree(outside)
    outcomes = []
    for args in (("verify", session), ("run", "--resume", session, "--no-rerun"),
                 ("report", session, "--out", tmp_path / "report"),
                 ("export", session, "--out", tmp_path / "export"),
                 ("replay", session, "--save", tmp_path / "replay.rrd")):
        code, _, err = cli(*args)
        outcome = ("hang" if code is None else "traceback" if "Traceback" in err
                   else "one-line error")
        FUZZ.tried("links and special files", outcome)
        outcomes.append((args[0], code, outcome, err))
    assert all(o == "one-line error" for _, _, o, _ in outcomes), outcomes
    if name == "session-json-tmp-link":
        # a name psychoclick never reads: the resume removes the link (never writing
        # through it) and finishes the session
        assert outcomes[1][1] == 0 and verify(session).ok, outcomes[1]
        assert not (session / file).is_symlink()
    else:
        assert outcomes[0][1] == 1, outcomes[0]  # verify fails
        assert outcomes[1][1] != 0, outcomes[1]  # and a resume refuses
        assert not (tmp_path / "export").exists()  # an export needs a session that verifies
    lost = sum(1 for k, v in before.items() if digest_tree(outside).get(k) != v)
    FUZZ.lost(lost, "links and special files")
    assert digest_tree(outside) == before  # nothing outside the session touched


# ---------------------------------------------------------------- who answered, and names


def test_a_persons_session_resumes_as_a_persons_with_the_printed_line(tmp_path):
    """The reproducer: a human session aborted, resumed with the line psychoclick prints:
    every row is a person's, and the record says so; the model may not finish it, and
    a person may not finish a model's session."""
    import subprocess
    import sys

    import pandas as pd

    from psychoclick.errors import SessionError

    protocol = tmp_path / "small.yaml"
    protocol.write_text(SMALL.replace("count: 3", "count: 1"))
    run = [sys.executable, "-m", "psychoclick", "run", str(protocol), "--out", str(tmp_path),
           "--participant", "human", "--no-rerun"]
    first = subprocess.run(run, input="y\nn\ny\n", capture_output=True, text=True,
                           timeout=HANG_S)
    assert first.returncode == 130, first.stderr
    printed = first.stderr.strip().splitlines()[-1].strip()
    assert printed.startswith("psychoclick run --resume "), first.stderr
    session = Path(printed.removeprefix("psychoclick run --resume "))
    with pytest.raises(SessionError, match="answered by a person"):
        run_session(None, resume=session, progress=False)  # the model: refused
    code, _, err = cli("run", "--resume", session, "--participant", "model")
    assert code == 1 and "a resume cannot change who answers" in err
    argv = printed.split()[1:]
    rest = subprocess.run([sys.executable, "-m", "psychoclick", *argv],
                          input="y\n" * 20, capture_output=True, text=True, timeout=HANG_S)
    assert rest.returncode == 0, rest.stderr
    rows = pd.read_csv(session / "trials.csv", keep_default_na=False, dtype=str)
    assert set(rows["responder"]) == {"human"} and (rows["p_yes"] == "").all()
    assert (rows["response_key"] != "").all()
    assert json.loads((session / "session.json").read_text())["responder"] == "human"
    assert verify(session).ok


def test_the_session_column_is_the_records_name_whatever_the_directory(sessions, tmp_path):
    """A resume through a renamed directory, or a link to it, keeps one name in every row."""
    import pandas as pd

    renamed = _copy(sessions["aborted"], tmp_path / "renamed-session")
    link = tmp_path / "via-link"
    link.symlink_to(renamed, target_is_directory=True)
    code, _, err = cli("run", "--resume", link, "--no-rerun")
    assert code == 0, err
    rows = pd.read_csv(renamed / "trials.csv", keep_default_na=False, dtype=str)
    assert set(rows["session"]) == {sessions["aborted"].name}
    assert verify(renamed).ok


def test_a_resume_under_other_versions_says_so_and_records_them(sessions, tmp_path):
    session = _copy(sessions["aborted"], tmp_path / "s")
    meta = json.loads((session / "session.json").read_text())
    meta["runs"][0]["versions"]["numpy"] = "1.0.0"
    (session / "session.json").write_text(json.dumps(meta, indent=2))
    code, _, err = cli("run", "--resume", session, "--no-rerun")
    assert code == 0, err
    assert "resuming under other versions than the session started with: numpy 1.0.0 ->" in err
    runs = json.loads((session / "session.json").read_text())["runs"]
    assert [r["kind"] for r in runs] == ["start", "resume"]
    assert runs[1]["versions"]["numpy"] != "1.0.0"


def test_what_a_killed_report_or_export_left_is_removed_and_named(sessions, tmp_path):
    """A report or an export is written into a staging directory renamed into place; one
    killed mid-way leaves only that, which the next run removes (its writer's lock is free)
    and says so, leaving a live writer's alone."""
    import fcntl

    session = _copy(sessions["complete"], tmp_path / "s")
    out = tmp_path / "report"
    dead = tmp_path / ".report.report-999-dead"
    dead.mkdir()
    (dead / ".writer").touch()
    (dead / "stats.json").write_text("{half")
    live = tmp_path / ".report.report-998-live"
    live.mkdir()
    with open(live / ".writer", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        code, _, err = cli("report", session, "--out", out, "--format", "md")
    assert code == 0, err
    assert not dead.exists() and live.exists()
    assert ".report.report-999-dead" in err and "removed what killed reports left" in err
    assert (out / "stats.json").is_file() and not (out / ".writer").exists()
    leftover = tmp_path / ".export.export-997-dead"
    leftover.mkdir()
    (leftover / ".writer").touch()
    code, _, err = cli("export", session, "--out", tmp_path / "export")
    assert code == 0 and not leftover.exists() and "removed what killed exports left" in err
