"""Fixtures of the device tests: emulator processes, started on first use and killed at the
end of the session (device/emulation.py)."""

from __future__ import annotations

import pytest
from device.emulation import EmulatorProcess


@pytest.fixture(scope="session")
def emulators():
    """Start emulators on first use, kill every one at the end of the session."""
    started: dict[tuple, EmulatorProcess] = {}

    def get(*args: str, pty: bool = False, fresh: bool = False) -> EmulatorProcess:
        key = (args, pty)
        if fresh or key not in started or started[key].proc.poll() is not None:
            if key in started:
                started[key].kill()
            started[key] = EmulatorProcess(*args, pty=pty)
        return started[key]

    yield get
    for e in started.values():
        e.kill()


@pytest.fixture(scope="session")
def max_emulator(emulators):
    return emulators("--speed", "max")
