"""What an emulator is started with: the plate, the speed, and the injected faults (test only)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

from psychoclick.errors import ParameterError
from psychoclick.physics.plate import PlateParameters

FAULT_KEYS = ("corrupt-after", "drop-after", "stall-after", "close-after", "version")


@dataclass(frozen=True, kw_only=True)
class Faults:
    """Injected faults (the package docstring); None: off. Counts are frames sent by the
    process."""

    corrupt_after: int | None = None
    drop_after: int | None = None
    stall_after: int | None = None
    close_after: int | None = None
    version: int | None = None


def parse_faults(texts: Sequence[str]) -> Faults:
    """``["drop-after=50", ...]`` -> :class:`Faults` (ParameterError naming a bad one)."""
    values = {}
    for text in texts:
        key, _, value = text.partition("=")
        if key not in FAULT_KEYS or not value.isdigit():
            raise ParameterError(f"'--fault' must be KEY=N with KEY one of {FAULT_KEYS} "
                                 f"(got {text!r})")
        values[key.replace("-", "_")] = int(value)
    return Faults(**values)


@dataclass(frozen=True, kw_only=True)
class EmulatorSettings:
    plate: PlateParameters = field(default_factory=PlateParameters)
    speed: Literal["realtime", "max"] = "realtime"
    faults: Faults = field(default_factory=Faults)
    firmware_id: str = "psychoclick-emulator"


def corrupt(frame: bytes) -> bytes:
    """The frame with one bit flipped in its middle, never making or breaking a SLIP byte
    (so the receiver sees a frame of the right length that fails its CRC)."""
    data = bytearray(frame)
    special = (0xC0, 0xDB, 0xDC, 0xDD)
    i = len(data) // 2
    while data[i] in special or data[i] ^ 1 in special or data[i - 1] == 0xDB:
        i += 1
    data[i] ^= 1
    return bytes(data)
