"""Argument checks shared by the adaptive procedures.

Each returns the value normalised (a float, an int, a bool, a tuple) or raises
:class:`~psychoclick.errors.ParameterError` with a message in the shape
``'field' must ... (got field=value)``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import numpy as np

from psychoclick.adaptive.procedure import Trial
from psychoclick.errors import ParameterError


def as_real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{name!r} must be a number (got {name}={value!r})")
    out = float(value)
    if not math.isfinite(out):
        raise ParameterError(f"{name!r} must be finite (got {name}={value!r})")
    return out


def as_optional_real(name: str, value: object) -> float | None:
    return None if value is None else as_real(name, value)


def as_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(f"{name!r} must be an integer (got {name}={value!r})")
    if value < minimum:
        raise ParameterError(f"{name!r} must be at least {minimum} (got {name}={value!r})")
    return int(value)


def as_optional_int(name: str, value: object, minimum: int) -> int | None:
    return None if value is None else as_int(name, value, minimum)


def as_choice(name: str, value: object, choices: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in choices:
        allowed = ", ".join(repr(c) for c in choices)
        raise ParameterError(f"{name!r} must be one of {allowed} (got {name}={value!r})")
    return value


def as_response(value: object, where: str) -> bool:
    # bool, numpy.bool_ and the integers 0/1 only: bool("no") would be True.
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, numbers.Integral) and value in (0, 1):
        return bool(value)
    raise ParameterError(
        f"'response' must be a bool (True = 'yes') (got {where}response={value!r})"
    )


def as_level(value: object, where: str, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"'level' must be a number (got {where}level={value!r})")
    out = float(value)
    if not math.isfinite(out):
        raise ParameterError(f"'level' must be finite (got {where}level={value!r})")
    if positive and out <= 0.0:
        raise ParameterError(
            f"'level' must be greater than 0 for a 'log' or 'db' staircase (got {where}level={out!r})"
        )
    return out


def as_history(history: object, positive: bool) -> tuple[Trial, ...]:
    """``history`` as a tuple of (level, response) pairs, each checked."""
    if isinstance(history, str | bytes) or not isinstance(history, Sequence):
        raise ParameterError(
            f"'history' must be a sequence of (level, response) pairs (got history={history!r})"
        )
    out = []
    for i, trial in enumerate(history):
        if isinstance(trial, str | bytes) or not isinstance(trial, Sequence) or len(trial) != 2:
            raise ParameterError(
                f"'history' items must be (level, response) pairs (got history[{i}]={trial!r})"
            )
        where = f"history[{i}] "
        out.append((as_level(trial[0], where, positive), as_response(trial[1], where)))
    return tuple(out)


def check_bounds(settings: object, value_name: str) -> None:
    """``settings.min_value < settings.max_value`` and ``settings.<value_name>`` within them."""
    lo, hi = settings.min_value, settings.max_value  # type: ignore[attr-defined]
    value = getattr(settings, value_name)
    if lo is not None and hi is not None and not hi > lo:
        raise ParameterError(
            f"'max_value' must be greater than 'min_value' (got min_value={lo!r}, max_value={hi!r})"
        )
    if lo is not None and value < lo:
        raise ParameterError(
            f"{value_name!r} must be at least 'min_value' (got {value_name}={value!r}, min_value={lo!r})"
        )
    if hi is not None and value > hi:
        raise ParameterError(
            f"{value_name!r} must be at most 'max_value' (got {value_name}={value!r}, max_value={hi!r})"
        )


def clip(value: float, lo: float | None, hi: float | None) -> float:
    """``value`` clipped to [lo, hi]; None is unbounded."""
    if lo is not None and value < lo:
        return lo
    if hi is not None and value > hi:
        return hi
    return value
