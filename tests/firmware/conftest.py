"""Fixtures of the firmware tests: the tools (installed with apt-get as root when missing,
one process at a time, said in the run's header and in a warning), the builds, and firmware
processes on 127.0.0.1 killed at the end of the session."""

from __future__ import annotations

import os
import shutil
import subprocess
import warnings

import pytest
from support import firmware_packages_missing, install_lock


def _apt_install(packages: list[str]) -> subprocess.CompletedProcess:
    apt = shutil.which("apt-get")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    # no recommends: qemu-system-arm's pull in a desktop's worth of packages, unused here
    command = [apt, "install", "-y", "--no-install-recommends", *packages]
    done = subprocess.run(command, capture_output=True, text=True, timeout=1800, env=env)
    if done.returncode != 0:  # a fresh CI image has no package lists yet
        subprocess.run([apt, "update"], capture_output=True, timeout=900, env=env)
        done = subprocess.run(command, capture_output=True, text=True, timeout=1800, env=env)
    return done


@pytest.fixture(scope="session")
def firmware_tools() -> None:
    """cc, make, arm-none-eabi-gcc (with newlib) and qemu-system-arm on PATH."""
    missing, packages = firmware_packages_missing()
    if not missing:
        return
    if not (hasattr(os, "geteuid") and os.geteuid() == 0) or shutil.which("apt-get") is None:
        pytest.skip(f"{', '.join(missing)} not found and cannot install (needs root and apt-get)")
    with install_lock("firmware"):
        missing, packages = firmware_packages_missing()  # another worker may have installed
        if not missing:
            return
        print(f"\nfirmware tests: apt-get install -y --no-install-recommends "
              f"{' '.join(packages)} ...", flush=True)
        done = _apt_install(packages)
        still, _ = firmware_packages_missing()
        if done.returncode != 0 or still:
            pytest.fail(f"apt-get install {' '.join(packages)} failed:\n{done.stderr[-2000:]}")
        warnings.warn(f"the firmware tests installed {' '.join(packages)} with apt-get",
                      UserWarning, stacklevel=1)


@pytest.fixture(scope="session")
def built(firmware_tools):
    """Build a target once per session (make -C firmware TARGET, under a lock: two xdist
    workers must not write the same objects); returns its path."""
    from psychoclick.device import firmware

    paths: dict[str, object] = {}

    def get(target: str):
        if target not in paths:
            with install_lock("firmware-build"):
                paths[target] = firmware.build(target)
        return paths[target]

    return get


@pytest.fixture(scope="session")
def lib(built):
    from firmware.fwlib import FirmwareLib

    return FirmwareLib(built("lib"))


@pytest.fixture(scope="session")
def firmwares(built):
    """Start firmware processes on first use (psychoclick.device.firmware.start), kill every
    one at the end of the session."""
    from psychoclick.device import firmware

    started: dict[tuple, firmware.FirmwareProcess] = {}

    def get(kind: str = "host", *, fresh: bool = False, **options):
        key = (kind, tuple(sorted(options.items())))
        old = started.get(key)
        if fresh or old is None or old.proc.poll() is not None:
            if old is not None:
                old.kill()
            built("stm32f405" if kind == "qemu" else "asan" if options.get("sanitize") else "host")
            started[key] = firmware.start(kind, **options)
        return started[key]

    yield get
    for fw in started.values():
        fw.kill()


@pytest.fixture
def host_fw(firmwares):
    """The host build at --speed max, shared by the tests (started again if a test killed
    or replaced it)."""
    return firmwares("host", speed="max")


@pytest.fixture
def qemu_fw(built, tmp_path):
    """The STM32F405 build under QEMU for one test, its debug console in ``.diag``: stopped
    at the test's end (an idle QEMU runs its clock as fast as it can, a whole core)."""
    from psychoclick.device import firmware

    built("stm32f405")
    fw = firmware.start("qemu", diag=tmp_path / "usart2.txt")
    yield fw
    fw.kill()
