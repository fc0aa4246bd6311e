"""``psychoclick emulate --firmware host|qemu``: builds and starts the reference firmware as
the device, its URL on the first line like the Python emulator's, the firmware stopped with
the command; and the options that do not go with it refused in one line."""

from __future__ import annotations

import select
import subprocess
import sys
import time

import pytest

from psychoclick.cli import main as cli
from psychoclick.device.serial_backend import SerialDevice
from psychoclick.errors import DeviceError

#: a hang guard far from the normal start (a build from scratch takes ~20 s)
START_TIMEOUT_S = 300


def _start(*args):
    proc = subprocess.Popen([sys.executable, "-m", "psychoclick", "emulate", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + START_TIMEOUT_S
    while not select.select([proc.stdout], [], [], 0.5)[0]:
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"emulate did not start: {proc.stderr.read()}")
    line = proc.stdout.readline().strip()
    assert line.startswith("listening on socket://127.0.0.1:"), line
    return proc, line.removeprefix("listening on ")


@pytest.mark.parametrize("kind", ["host", "qemu"])
def test_emulate_firmware_is_a_device(built, kind, capsys):
    built("stm32f405" if kind == "qemu" else "host")
    proc, url = _start("--firmware", kind, "--tcp", "127.0.0.1:0")
    try:
        assert cli.main(["device", "info", url, "--timeout", "30"]) == 0
        out = capsys.readouterr().out
        assert "firmware: psychoclick-fw/" + ("stm32f405 (qemu)" if kind == "qemu" else
                                              "host (realtime)") in out
        with SerialDevice(url=url, timeout_s=30) as dev:
            assert dev.reproducible
    finally:
        proc.terminate()
        assert proc.wait(timeout=30) in (0, 130, -15)
    # the firmware went with the command: nobody listens any more
    with pytest.raises(DeviceError, match="cannot open"):
        SerialDevice(url=url, timeout_s=1)


@pytest.mark.parametrize("args, match", [
    (["--firmware", "host", "--tcp", "0", "--fault", "drop-after=3"], "'--fault' is the Python"),
    (["--firmware", "qemu", "--tcp", "0", "--speed", "realtime"], "--speed realtime needs the host"),
    (["--firmware", "qemu", "--pty"], "link is TCP"),
])
def test_options_the_firmware_does_not_take(built, args, match, capsys):
    built("host")
    assert cli.main(["emulate", *args]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err, err
