"""The reference firmware (``firmware/``): build it and start it as a device on 127.0.0.1.

Two builds of the same C core (firmware/README.md): ``host``, a POSIX process that listens on
TCP or a pty and paces its 10 kHz tick in real time or runs it as fast as the host reads; and
``qemu``, the STM32F405 ELF run by ``qemu-system-arm -M netduinoplus2`` (QEMU's STM32F405
board), whose USART1 is the byte link on a TCP port. Both print nothing of their own: the
host build's first stdout line is its address, and :func:`start` prints QEMU's once QEMU
accepts connections. ``make -C firmware`` only rebuilds what changed, so :func:`build` costs
a few milliseconds once built.

QEMU runs with ``-icount shift=0,sleep=off``: its virtual clock counts one nanosecond per
instruction and jumps over idle time, so the firmware's cycle counter counts instructions
(the control tick's instruction budget, firmware/README.md) and the emulated board runs as
fast as QEMU goes, not in real time (QEMU 7.2 keeps no steady 10 kHz in real time).
"""

from __future__ import annotations

import select
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from psychoclick.errors import DeviceError

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "firmware"
KINDS = ("host", "qemu")
SPEEDS = ("realtime", "max")
#: the packages that provide the tools, on Debian and Ubuntu
PACKAGES = {"arm-none-eabi-gcc": "gcc-arm-none-eabi (and libnewlib-arm-none-eabi)",
            "qemu-system-arm": "qemu-system-arm", "make": "make", "cc": "gcc"}
#: QEMU's virtual clock: one ns per instruction, idle time skipped
QEMU_ICOUNT = "shift=0,sleep=off"
START_TIMEOUT_S = 60.0


def _need(tool: str) -> str:
    found = shutil.which(tool)
    if not found:
        raise DeviceError(f"the firmware needs {tool} (Debian package {PACKAGES[tool]}): "
                          f"not found on PATH")
    return found


def build_dir() -> Path:
    return FIRMWARE / "build"


def build(target: str) -> Path:
    """``make -C firmware TARGET`` (host, stm32f405, lib, asan, fuzz); returns the built
    file. A one-line DeviceError if a tool is missing or the build fails."""
    if not (FIRMWARE / "Makefile").exists():
        raise DeviceError(f"the firmware sources are not here ({FIRMWARE}): --firmware needs "
                          f"a psychoclick source checkout")
    _need("make")
    _need("cc")
    if target == "stm32f405":
        _need("arm-none-eabi-gcc")
    r = subprocess.run(["make", "-s", "-C", str(FIRMWARE), target], capture_output=True,
                       text=True)
    if r.returncode != 0:
        last = (r.stderr.strip() or r.stdout.strip()).splitlines()
        raise DeviceError(f"make -C firmware {target} failed: {last[-1] if last else r.returncode}")
    out = build_dir()
    return {"host": out / "host" / "psychoclick-fw",
            "lib": out / "host" / "libpsychoclick_fw.so",
            "asan": out / "host-asan" / "psychoclick-fw",
            "fuzz": out / "host-asan" / "fuzz-frames",
            "stm32f405": out / "stm32f405" / "psychoclick-fw.elf"}[target]


def size_report() -> str:
    """The ELF's ``arm-none-eabi-size`` and its share of the F405's flash and RAM."""
    r = subprocess.run(["make", "-s", "-C", str(FIRMWARE), "size"], capture_output=True,
                       text=True, check=True)
    return r.stdout.strip()


def qemu_command(elf: Path, host: str, port: int, *, diag: Path | None = None,
                 pty: bool = False) -> list[str]:
    """The QEMU command line: netduinoplus2, USART1 on TCP (or a pty), USART2 (the debug
    console: a line of tick figures per trial) to ``diag`` if given."""
    serial = "pty" if pty else f"tcp:{host}:{port},server=on,wait=off"
    return [_need("qemu-system-arm"), "-M", "netduinoplus2", "-nographic", "-monitor", "none",
            "-kernel", str(elf), "-serial", serial,
            "-serial", f"file:{diag}" if diag else "null", "-icount", QEMU_ICOUNT]


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the parent dies (Linux), so a QEMU started
    here never outlives the process that started it, even one killed with SIGKILL."""
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def free_port(host: str) -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


@dataclass(kw_only=True, eq=False)
class FirmwareProcess:
    """A running firmware: ``url`` to open it with (``socket://`` or ``serial://``)."""

    kind: str
    proc: subprocess.Popen
    url: str
    diag: Path | None = None
    _closed: bool = field(default=False, repr=False)

    def kill(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        for stream in (self.proc.stdout, self.proc.stderr):
            if stream:
                stream.close()

    def __enter__(self) -> FirmwareProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.kill()


def _wait_listening(host: str, port: int, proc: subprocess.Popen, deadline: float) -> None:
    """Until QEMU accepts on host:port (a connection opened and closed: QEMU's socket
    chardev then listens again; the firmware sees no bytes)."""
    while True:
        if proc.poll() is not None:
            err = proc.stderr.read().strip().splitlines() if proc.stderr else []
            raise DeviceError(f"qemu-system-arm exited ({err[-1] if err else proc.returncode})")
        try:
            with socket.create_connection((host, port), timeout=0.5):
                return
        except OSError:
            if time.monotonic() > deadline:
                raise DeviceError(f"qemu-system-arm did not listen on {host}:{port} within "
                                  f"{START_TIMEOUT_S:g} s") from None
            time.sleep(0.05)


def _wait_answering(host: str, port: int, proc: subprocess.Popen, deadline: float) -> None:
    """Until the firmware answers a HELLO. QEMU listens before the guest has enabled
    USART1, and its USART model drops the bytes that arrive before that: a host that
    connected at once lost its HELLO and waited out its timeout (seen on a loaded machine).
    So the HELLO is repeated, every 0.5 s, on one connection that is then closed; the
    host's own handshake discards what this session leaves (a heartbeat)."""
    from psychoclick.device.serial_backend import Link, open_port

    url = f"socket://{host}:{port}"
    link = Link(open_port(url, timeout_s=0.5), timeout_s=0.5)
    try:
        while True:
            if proc.poll() is not None:
                raise DeviceError(f"qemu-system-arm exited ({proc.returncode})")
            try:
                link.handshake()
                return
            except DeviceError:
                if time.monotonic() > deadline:
                    raise DeviceError(f"the firmware under QEMU did not answer HELLO on {url} "
                                      f"within {START_TIMEOUT_S:g} s") from None
    finally:
        link.close()


def _read_url(proc: subprocess.Popen, deadline: float, what: str) -> str:
    while not select.select([proc.stdout], [], [], 0.2)[0]:
        if proc.poll() is not None or time.monotonic() > deadline:
            err = proc.stderr.read().strip() if proc.stderr else ""
            raise DeviceError(f"{what} did not start: {err or proc.returncode}")
    line = proc.stdout.readline().strip()
    prefix = "listening on "
    if not line.startswith(prefix):
        raise DeviceError(f"{what} said {line!r}, not 'listening on URL'")
    return line[len(prefix):]


def start(kind: str, *, host: str = "127.0.0.1", port: int = 0, pty: bool = False,
          speed: str = "max", plate: Sequence[float] | None = None, sanitize: bool = False,
          diag: Path | None = None) -> FirmwareProcess:
    """Build (if needed) and start the firmware. ``kind``: host or qemu; ``plate``: the 8
    numbers of HELLO_INFO's plate (host only; QEMU's build stores the paper's); ``sanitize``:
    the host build under ASan and UBSan; ``diag``: QEMU's debug console to this file."""
    if kind not in KINDS:
        raise DeviceError(f"'firmware' must be one of {KINDS} (got {kind!r})")
    if speed not in SPEEDS:
        raise DeviceError(f"'speed' must be one of {SPEEDS} (got {speed!r})")
    deadline = time.monotonic() + START_TIMEOUT_S
    if kind == "host":
        exe = build("asan" if sanitize else "host")
        cmd = [str(exe), "--pty"] if pty else [str(exe), "--tcp", f"{host}:{port}"]
        cmd += ["--speed", speed]
        if plate is not None:
            cmd += ["--plate", ",".join(repr(float(x)) for x in plate)]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                preexec_fn=_die_with_parent)
        try:
            url = _read_url(proc, deadline, "psychoclick-fw")
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        return FirmwareProcess(kind=kind, proc=proc, url=url)
    if plate is not None:
        raise DeviceError("the QEMU build stores the paper's plate (firmware/stm32f405/main.c): "
                          "another plate needs the host build (--firmware host)")
    if speed == "realtime":
        raise DeviceError("the QEMU build runs on QEMU's instruction-counting clock, as fast "
                          "as QEMU goes: --speed realtime needs the host build "
                          "(--firmware host)")
    if pty:
        raise DeviceError("the QEMU build's link is TCP (--tcp HOST:PORT)")
    elf = build("stm32f405")
    for _attempt in range(3):
        p = port or free_port(host)
        proc = subprocess.Popen(qemu_command(elf, host, p, diag=diag), stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                preexec_fn=_die_with_parent)
        try:
            _wait_listening(host, p, proc, deadline)
            _wait_answering(host, p, proc, deadline)
        except DeviceError:
            proc.kill()
            proc.wait()
            if port or time.monotonic() > deadline:
                raise
            continue  # the free port was taken meanwhile: another one
        return FirmwareProcess(kind=kind, proc=proc, url=f"socket://{host}:{p}", diag=diag)
    raise DeviceError(f"qemu-system-arm did not start on {host}")


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def serve(kind: str, *, host: str, port: int, pty: bool, speed: str,
          plate: Sequence[float] | None, announce) -> int:
    """``psychoclick emulate --firmware KIND``: start it, announce its URL, wait until it
    exits or the command is interrupted or terminated (the firmware is stopped then)."""
    fw = start(kind, host=host, port=port, pty=pty, speed=speed, plate=plate)
    announce(f"listening on {fw.url}")
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        code = fw.proc.wait()
    finally:
        signal.signal(signal.SIGTERM, previous)
        fw.kill()
    if code:
        raise DeviceError(f"the {kind} firmware exited with status {code}")
    return 0


def which_tools() -> dict[str, str | None]:
    """The tools the firmware builds and runs with, where found (the tests' header)."""
    return {t: shutil.which(t) for t in ("cc", "make", "arm-none-eabi-gcc", "qemu-system-arm")}

