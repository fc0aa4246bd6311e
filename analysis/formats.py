"""How the report writes a number: significant digits, fixed decimals, percentages, p values.

Every function takes a JSON value of ``stats.json`` (``None`` for a missing value, shown as an
en dash) and returns text; the templates never format a number themselves, so the HTML and the
Markdown show the same digits.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

MISSING = "–"
NBSP = "\u00a0"  # "<\u00a00.0001" never breaks between the sign and the number


def number(value: Any, digits: int = 3) -> str:
    """``digits`` significant digits, en dash for a missing value."""
    if value is None:
        return MISSING
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}g}"


def fixed(value: Any, decimals: int = 2) -> str:
    if value is None:
        return MISSING
    rounded = round(value, decimals)
    # -1e-17 (float noise on an exactly 0 criterion) must not print as "-0.00".
    return f"{rounded + 0.0 if rounded != 0 else 0.0:.{decimals}f}"


def percent(fraction: Any, decimals: int = 1) -> str:
    return MISSING if fraction is None else f"{100 * fraction:.{decimals}f}"


def p_value(value: Any) -> str:
    if value is None:
        return MISSING
    return f"<{NBSP}0.0001" if value < 1e-4 else f"{value:.4f}"


def p_clause(value: Any) -> str:
    """ "p = 0.0123" or "p < 0.0001" inside a sentence."""
    text = p_value(value)
    return f"p{NBSP}{text}" if text.startswith("<") else f"p{NBSP}={NBSP}{text}"


def interval(low: Any, high: Any, formatter: Callable[[Any], str] = number) -> str:
    """``[low, high]``; an interval whose ends print the same is no interval and says so."""
    if low is None or high is None:
        return MISSING
    shown_low, shown_high = formatter(low), formatter(high)
    if shown_low == shown_high:
        return f"{shown_low} (no spread; no interval)"
    return f"[{shown_low}, {shown_high}]"


def rank_biserial_interval(low: Any, high: Any) -> str:
    """The bootstrap interval of a matched-pairs rank-biserial r.

    When every participant's difference has the same sign, r is exactly +-1 in every resample:
    the percentile interval collapses onto [1.00, 1.00], which reads as a precise estimate but
    only says that all pairs agree.
    """
    if low is None or high is None:
        return MISSING
    if fixed(low) == fixed(high):
        if abs(low) == 1.0:
            return f"{fixed(low)} (all pairs agree; no interval)"
        return f"{fixed(low)} (every resample gives it; no interval)"
    return f"[{fixed(low)}, {fixed(high)}]"
