"""``psychoclick replay`` never hangs and never says what did not happen (issue 13, item 10
and the replay cases of 8, 12 and 13): a display that does not answer is found out within
seconds, the viewer is said to be open only when it is, ``--web`` listens where it says
(127.0.0.1 unless ``--bind``), and every bad input ends in one line, exit 1 or 2, with
nothing written. No test opens a viewer (conftest.py); sockets are on 127.0.0.1 or in
tmp_path; every subprocess has a timeout."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from support import HANG_S

from psychoclick.cli import replay as replay_command
from psychoclick.cli.main import command_parser
from psychoclick.record.format import RECORDING_FILE
from psychoclick.viewer import display, replay, web
from psychoclick.viewer.recording import write_recording

# The real viewer entry points, before the autouse fixture replaces them.
REAL_OPEN_IN_VIEWER = replay.open_in_viewer
REAL_SPAWN_VIEWER = replay.spawn_viewer
ROOT = Path(__file__).resolve().parents[2]
UNUSED_DISPLAY = 987  # /tmp/.X11-unix/X987: checked absent where it matters


def replay_main(argv: list[str], **kwargs: object) -> int:
    return replay_command.run(command_parser("replay").parse_args(argv), **kwargs)


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and captured.out == ""
    assert captured.err.count("\n") == 1, captured.err
    assert captured.err.startswith("psychoclick replay: ")
    return captured.err


@pytest.fixture
def listener(tmp_path: Path) -> Iterator[socket.socket]:
    """A socket listening on 127.0.0.1 (a server that answers)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield s


def _unix_listener(path: Path) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(str(path))
    s.listen()
    return s


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ----------------------------------------------------------------------- the display


def test_a_display_is_usable_only_if_it_answers(tmp_path: Path, listener: socket.socket) -> None:
    def problem(environ: dict[str, str]) -> str | None:
        return display.display_problem(environ, "linux", x11_dir=tmp_path, timeout_s=HANG_S)

    assert "neither DISPLAY nor WAYLAND_DISPLAY" in problem({})
    assert display.display_problem({}, "darwin") is None
    dead = problem({"DISPLAY": ":5"})
    assert dead == f"DISPLAY=:5 names no running X server (nothing answers on {tmp_path}/X5)"
    with _unix_listener(tmp_path / "X5"):
        assert problem({"DISPLAY": ":5"}) is None
        assert problem({"DISPLAY": "unix:5.0"}) is None
    assert "is not an X display name" in problem({"DISPLAY": "nonsense"})

    # DISPLAY=HOST:N is TCP port 6000 + N (an SSH-forwarded display is localhost:10)
    port = listener.getsockname()[1]
    assert port > display.X11_TCP_BASE_PORT  # ephemeral ports are
    assert problem({"DISPLAY": f"127.0.0.1:{port - display.X11_TCP_BASE_PORT}"}) is None
    closed = _free_port()
    assert "nothing answers on 127.0.0.1:" in problem(
        {"DISPLAY": f"127.0.0.1:{closed - display.X11_TCP_BASE_PORT}"}
    )


def test_wayland_needs_its_socket(tmp_path: Path) -> None:
    def problem(environ: dict[str, str]) -> str | None:
        return display.display_problem(environ, "linux", x11_dir=tmp_path, timeout_s=HANG_S)

    wayland = {"WAYLAND_DISPLAY": "wayland-3", "XDG_RUNTIME_DIR": str(tmp_path)}
    assert "names no running compositor" in problem(wayland)
    assert "XDG_RUNTIME_DIR" in problem({"WAYLAND_DISPLAY": "wayland-3"})
    with _unix_listener(tmp_path / "wayland-3"):
        assert problem(wayland) is None
        assert problem({"WAYLAND_DISPLAY": str(tmp_path / "wayland-3")}) is None
    # either display answering is enough; both dead name both
    with _unix_listener(tmp_path / "X1"):
        assert problem({**wayland, "DISPLAY": ":1"}) is None
    both = problem({**wayland, "DISPLAY": ":1"})
    assert "WAYLAND_DISPLAY" in both and "DISPLAY=:1" in both


@pytest.mark.parametrize("selection", [[], ["--trial", "1"]])
def test_a_display_that_does_not_answer_says_what_to_do(
    session_dir: Path, tables, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, selection: list[str],
) -> None:
    trials, traces, meta = tables
    write_recording(session_dir / RECORDING_FILE, trials, traces, session_meta=meta)
    before = sorted(p.name for p in session_dir.iterdir())

    def probe(environ=None):  # the real probe, of X sockets in an empty directory
        return display.display_problem(environ, "linux", x11_dir=tmp_path)

    monkeypatch.setattr(replay, "display_problem", probe)
    environ = {"DISPLAY": f":{UNUSED_DISPLAY}"}
    assert replay_main([str(session_dir), *selection], environ=environ) == 2
    err = _one_line(capsys)
    assert f"no usable display: DISPLAY=:{UNUSED_DISPLAY} names no running X server" in err
    assert "--save FILE.rrd" in err and "--web" in err
    assert sorted(p.name for p in session_dir.iterdir()) == before


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="an X11 socket path")
def test_a_dead_display_ends_the_real_command_within_seconds(session_dir: Path) -> None:
    # The bug: the viewer failed to reach X and the command waited for it forever.
    if Path(f"/tmp/.X11-unix/X{UNUSED_DISPLAY}").exists():
        pytest.skip("display :987 exists here")
    env = {**os.environ, "DISPLAY": f":{UNUSED_DISPLAY}"}
    env.pop("WAYLAND_DISPLAY", None)
    out = subprocess.run(
        [sys.executable, "-m", "psychoclick", "replay", str(session_dir), "--trial", "1"],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=HANG_S,
    )
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.count("\n") == 1 and "no usable display" in out.stderr


# ------------------------------------------------------------- the viewer, if it opens


def test_opened_is_said_only_when_the_viewer_opened(
    session_dir: Path, tables, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    trials, traces, meta = tables
    write_recording(session_dir / RECORDING_FILE, trials, traces, session_meta=meta)
    monkeypatch.setattr(replay, "has_display", lambda environ=None: True)
    monkeypatch.setattr(replay, "display_problem", lambda environ=None: None)
    monkeypatch.setattr(replay, "open_in_viewer", REAL_OPEN_IN_VIEWER)
    # A "viewer" that fails as rerun does without X, and one that hands the file on.
    fails = "import sys; sys.stderr.write('Error: Failed to open connection to X server\\n'); " \
            "sys.exit(1)"
    monkeypatch.setattr(replay, "_viewer_command", lambda: [sys.executable, "-c", fails])
    assert replay_main([str(session_dir)]) == 1
    err = _one_line(capsys)
    assert "the Rerun viewer did not open (exit 1): Error: Failed to open connection" in err

    monkeypatch.setattr(replay, "_viewer_command", lambda: [sys.executable, "-c", "pass"])
    assert replay_main([str(session_dir)]) == 0
    assert capsys.readouterr().out == f"opened {session_dir / RECORDING_FILE} in the Rerun viewer\n"


def test_a_viewer_that_never_listens_ends_in_one_line(
    session_dir: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # The hang: the SDK flushed to a viewer that had died, with no timeout. Now the flush
    # is bounded; rerun raises RuntimeError("Flush timed out ...") when the bound is hit.
    monkeypatch.setattr(replay, "has_display", lambda environ=None: True)
    monkeypatch.setattr(replay, "display_problem", lambda environ=None: None)
    monkeypatch.setattr(replay, "spawn_viewer", REAL_SPAWN_VIEWER)
    bounds: list[float] = []

    def timed_out(*, timeout_sec: float = float("inf")) -> None:
        bounds.append(timeout_sec)
        raise RuntimeError("Flush timed out - not all log messages were sent")

    def spawn_nothing(*, recording, **_: object) -> None:  # a viewer that never listens
        monkeypatch.setattr(recording, "flush", timed_out)

    monkeypatch.setattr(replay.rr, "spawn", spawn_nothing)
    assert replay_main([str(session_dir), "--trial", "1"]) == 1
    err = _one_line(capsys)
    assert f"did not take the recording within {replay.VIEWER_FLUSH_TIMEOUT_S:g} s" in err
    assert bounds == [replay.VIEWER_FLUSH_TIMEOUT_S]


# ------------------------------------------------------------------------------ --web


def test_web_addresses() -> None:
    default = web.WebAddresses(web_port=9090, grpc_port=9876)
    assert default.bind == "127.0.0.1"
    assert default.url == "http://localhost:9090/?url=rerun%2Bhttp://127.0.0.1:9876/proxy"
    assert default.listening == "127.0.0.1:9090 (web viewer) and 127.0.0.1:9876 (recording)"
    everywhere = web.WebAddresses(bind="0.0.0.0", web_port=1, grpc_port=2)
    assert everywhere.listening.startswith("every interface: 0.0.0.0:1")
    assert everywhere.url == "http://localhost:1/?url=rerun%2Bhttp://127.0.0.1:2/proxy"
    lan = web.WebAddresses(bind="192.168.1.20", web_port=1, grpc_port=2)
    assert lan.url == "http://192.168.1.20:1/?url=rerun%2Bhttp://192.168.1.20:2/proxy"
    v6 = web.WebAddresses(bind="::1", web_port=1, grpc_port=2)
    assert v6.url == "http://[::1]:1/?url=rerun%2Bhttp://%5B::1%5D:2/proxy"  # [ ] quoted
    with pytest.raises(ValueError):
        web.WebAddresses(bind="localhost")


def test_the_cli_defaults_are_the_servers() -> None:
    assert replay_command.DEFAULT_BIND == web.DEFAULT_BIND
    assert replay_command.DEFAULT_WEB_PORT == web.DEFAULT_WEB_PORT
    assert replay_command.DEFAULT_GRPC_PORT == web.DEFAULT_GRPC_PORT
    args = command_parser("replay").parse_args(["s"])
    assert (args.bind, args.web_port, args.grpc_port) == ("127.0.0.1", 9090, 9876)
    assert command_parser("replay").parse_args(["s", "--bind", "::1"]).bind == "::1"


def test_a_taken_port_is_one_line(
    session_dir: Path, listener: socket.socket, capsys: pytest.CaptureFixture[str]
) -> None:
    taken = listener.getsockname()[1]
    argv = [str(session_dir), "--trial", "0", "--web", "--web-port", str(taken),
            "--grpc-port", str(_free_port())]
    assert replay_main(argv, environ={}, wait=_never_called) == 1
    err = _one_line(capsys)
    assert f"cannot listen on 127.0.0.1:{taken}" in err and "--web-port" in err


def test_a_server_that_fails_or_never_listens_is_one_line(
    session_dir: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    argv = [str(session_dir), "--trial", "0", "--web", "--web-port", str(_free_port()),
            "--grpc-port", str(_free_port())]
    failing = "import sys; sys.stderr.write('\\x1b[31mERROR\\x1b[0m bind failed\\n'); sys.exit(3)"
    monkeypatch.setattr(web, "rerun_command", lambda: [sys.executable, "-c", failing])
    assert replay_main(argv, environ={}, wait=_never_called) == 1
    assert "server stopped at once (exit 3): ERROR bind failed" in _one_line(capsys)

    # A server that never listens is waited for a bounded time, then stopped.
    monkeypatch.setattr(web, "READY_POLLS", 3)
    silent = "import threading; threading.Event().wait()"  # listens on nothing until stopped
    monkeypatch.setattr(web, "rerun_command", lambda: [sys.executable, "-c", silent])
    assert replay_main(argv, environ={}, wait=_never_called) == 1
    assert "did not listen on 127.0.0.1:" in _one_line(capsys)


def _never_called() -> None:
    raise AssertionError("served although the server did not start")


# ----------------------------------------------------------------- options and files


def test_save_to_a_directory_is_one_line(
    session_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "recordings"
    target.mkdir()
    assert replay_main([str(session_dir), "--trial", "0", "--save", str(target)], environ={}) == 1
    err = _one_line(capsys)
    assert f"cannot write {target}: it is a directory" in err
    assert list(target.iterdir()) == []


def test_save_below_a_file_is_one_line(
    session_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("mine")
    target = blocker / "x.rrd"
    assert replay_main([str(session_dir), "--trial", "0", "--save", str(target)], environ={}) == 1
    assert f"cannot write {target}" in _one_line(capsys)
    assert blocker.read_text() == "mine"


@pytest.mark.parametrize(
    "option",
    [
        ["--web-port", "99999999"],
        ["--web-port", "0"],
        ["--grpc-port", "65536"],
        ["--grpc-port", "http"],
        ["--bind", "localhost:80"],
        ["--bind", "999.1.1.1"],
    ],
)
def test_bad_web_options_are_usage_errors(
    capsys: pytest.CaptureFixture[str], option: list[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        command_parser("replay").parse_args(["s", "--web", *option])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("psychoclick replay: error: ") and f"argument {option[0]}:" in last
