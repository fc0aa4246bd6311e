"""``psychoclick replay``: the selection, the native viewer, ``--save`` and ``--web``
(fixtures in conftest.py; no test opens a viewer)."""

from __future__ import annotations

import socket
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader
from support import HANG_S

from psychoclick.cli import replay as replay_command
from psychoclick.cli.main import command_parser
from psychoclick.record.format import RECORDING_FILE
from psychoclick.viewer import recording as R
from psychoclick.viewer import replay
from psychoclick.viewer.recording import write_recording

# The real viewer entry points, before the autouse fixture replaces them.
REAL_SPAWN_VIEWER = replay.spawn_viewer


def replay_main(argv: list[str], **kwargs: object) -> int:
    """``psychoclick replay ARGV`` (``environ`` and ``wait`` as psychoclick.cli.replay.run)."""
    return replay_command.run(command_parser("replay").parse_args(argv), **kwargs)


def test_replay_save_contains_only_the_selection(
    session_dir: Path, tables, read_rrd, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sel.rrd"
    selection = ["--participant", "P02", "--trial", "1", "--trial", "2"]
    # environ={}: no display, which --save does not need.
    code = replay_main([str(session_dir), *selection, "--save", str(out)], environ={})
    assert code == 0
    assert "wrote" in capsys.readouterr().out
    rrd = read_rrd(out)
    # Numbers and session_time of the full session (P02's trials are rows 3-5).
    seq, participants = rrd.column("/trials", "participant", "trial")
    assert seq.tolist() == [4, 5]
    assert [p[0] for p in participants] == ["P02", "P02"]
    trials, traces, meta = tables
    full = read_rrd(write_recording(tmp_path / "full.rrd", trials, traces, session_meta=meta))
    # The selection's samples are the full recording's samples of those two trials.
    slots = replay.build_replay(session_dir).slots
    t_sel, f_sel = rrd.scalars(R.FORCE, "session_time")
    t_full, f_full = full.scalars(R.FORCE, "session_time")
    keep = np.zeros(len(t_full), dtype=bool)
    for key in (("P02", 1), ("P02", 2)):
        start = round(slots[key].offset_s * 1e9)
        keep |= (t_full >= start) & (t_full < start + round(slots[key].duration_s * 1e9))
    np.testing.assert_array_equal(t_sel, t_full[keep])
    np.testing.assert_array_equal(f_sel, f_full[keep])
    # A selection is another recording for the viewer (same id would merge them).
    ids = {RrdReader(f).recordings()[0].recording_id for f in (out, tmp_path / "full.rrd")}
    assert len(ids) == 2


def test_no_display_says_what_to_do(
    session_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(replay, "has_display", lambda environ=None: False)
    assert replay_main([str(session_dir), "--trial", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "--save FILE.rrd" in err and "rerun FILE.rrd" in err and "--web" in err


def test_native_viewer_paths(
    session_dir: Path, tables, read_rrd, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With a display: the session's recording.rrd is opened as is, a selection is streamed."""
    monkeypatch.setattr(replay, "has_display", lambda environ=None: True)
    monkeypatch.setattr(replay, "display_problem", lambda environ=None: None)  # it answers
    trials, traces, meta = tables
    write_recording(session_dir / RECORDING_FILE, trials, traces, session_meta=meta)
    opened: list[Path] = []
    monkeypatch.setattr(replay, "open_in_viewer", opened.append)
    assert replay_main([str(session_dir)]) == 0
    assert opened == [session_dir / RECORDING_FILE]

    streamed = tmp_path / "streamed.rrd"

    def fake_spawn(*, recording: rr.RecordingStream, **_: object):
        # Where the viewer would be: a file sink (the replay sends the blueprint itself,
        # once it knows the bounds of what it sent).
        recording.save(streamed)

    monkeypatch.setattr(replay, "spawn_viewer", REAL_SPAWN_VIEWER)
    monkeypatch.setattr(replay.rr, "spawn", fake_spawn)
    assert replay_main([str(session_dir), "--participant", "P01", "--trial", "2"]) == 0
    seq, recorded = read_rrd(streamed).column("/trials", "trial_index", "trial")
    assert seq.tolist() == [2] and recorded == [[2]]
    assert read_rrd(streamed).scalars(R.VOLTAGE, "session_time")[0].size
    assert len(RrdReader(streamed).blueprints()) == 1


def test_has_display() -> None:
    assert not replay.has_display({}, "linux")
    assert replay.has_display({"DISPLAY": ":0"}, "linux")
    assert replay.has_display({"WAYLAND_DISPLAY": "wayland-0"}, "linux")
    assert replay.has_display({}, "darwin")


def test_unknown_selection_lists_what_exists(
    session_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert replay_main([str(session_dir), "--trial", "7", "--save", "x.rrd"]) == 2
    err = capsys.readouterr().err
    assert "unknown trial_index 7" in err and "P01: 0-2" in err and "P02: 0-2" in err
    assert replay_main([str(session_dir), "--participant", "P9"]) == 2
    assert "unknown participant 'P9': the session has 'P01', 'P02'" in capsys.readouterr().err


def test_missing_session_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert replay_main([str(tmp_path), "--save", str(tmp_path / "x.rrd")]) == 1
    assert "trials.csv" in capsys.readouterr().err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_web_prints_a_url_that_serves_the_viewer(
    session_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    web_port, grpc_port = _free_port(), _free_port()
    pages: list[int] = []

    listening: list[set[str]] = []

    def visit() -> None:  # stands in for "serve until Ctrl-C"
        with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=HANG_S) as page:
            pages.append(page.status)
        listening.append(_listening_addresses({web_port, grpc_port}))

    argv = [str(session_dir), "--trial", "0", "--web", "--web-port", str(web_port)]
    code = replay_main([*argv, "--grpc-port", str(grpc_port)], environ={}, wait=visit)
    assert code == 0 and pages == [200]
    out = capsys.readouterr().out
    assert f"http://localhost:{web_port}/?url=rerun%2Bhttp://127.0.0.1:{grpc_port}/proxy" in out
    # Bound to the loopback only (the SDK's own servers listen on 0.0.0.0), and said so.
    assert f"listening on 127.0.0.1:{web_port} (web viewer) and 127.0.0.1:{grpc_port}" in out
    if listening[0] is not None:
        assert listening == [{"127.0.0.1"}]
    assert out.count("\n") == 1


def _listening_addresses(ports: set[int]) -> set[str] | None:
    """The IPv4 addresses that listen on ``ports`` (Linux's /proc/net/tcp; None elsewhere)."""
    table = Path("/proc/net/tcp")
    if not table.is_file():
        return None
    addresses = set()
    for line in table.read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        address, port = local.split(":")
        if state == "0A" and int(port, 16) in ports:  # 0A: LISTEN
            addresses.add(socket.inet_ntoa(bytes.fromhex(address)[::-1]))
    return addresses
