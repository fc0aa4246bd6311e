"""The exception hierarchy: every error psychoclick raises on purpose is one of these.

Messages name the field, the rule and the value found (and, for files, the path and line),
in the shape ``'f2_n' must be greater than 'f1_n' (got f1_n=0.7, f2_n=0.4)``.
"""

from __future__ import annotations


class PsychoclickError(Exception):
    """Base class of psychoclick's own errors."""


class ParameterError(PsychoclickError, ValueError):
    """A parameter violates a rule (range, ordering, type)."""


class PlateFileError(ParameterError):
    """A plate file cannot be read or does not have the plate-file shape."""


class ProtocolError(PsychoclickError, ValueError):
    """A protocol file is invalid. ``issues`` holds every problem found, not only the first."""

    def __init__(self, message: str, issues: list | None = None):
        super().__init__(message)
        self.issues = list(issues or [])


class DeviceError(PsychoclickError, RuntimeError):
    """A device backend failed or was used outside its contract."""


class SessionError(PsychoclickError, RuntimeError):
    """A session directory cannot be created, resumed or written."""


def require(condition: bool, message: str) -> None:
    """Raise :class:`ParameterError` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise ParameterError(message)


class IdentificationError(PsychoclickError, ValueError):
    """A system identification cannot be made or is not reliable. ``reasons`` lists why."""

    def __init__(self, message: str, reasons: list[str] | None = None):
        super().__init__(message)
        self.reasons = list(reasons or [])


class OutputPathError(PsychoclickError, ValueError):
    """A command's output directory cannot be used, or a file it would write lies outside
    that directory (a symbolic link, ``..``) or is a directory."""
