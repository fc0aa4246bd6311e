"""Values shown in messages, cut short.

A cell of trials.csv can hold anything, a 5 MB string included; an error or a warning that
echoes it in full floods the terminal and the report's notes. Every value that a message
shows goes through :func:`shown` (a value, quoted) or :func:`cut` (free text), which keep it
to one line of at most :data:`LIMIT` characters.
"""

from __future__ import annotations

LIMIT = 80
ELLIPSIS = "..."


def cut(text: object, limit: int = LIMIT) -> str:
    """``str(text)`` on one line (runs of whitespace become one space), at most ``limit``
    characters, ending with "..." when it was cut."""
    raw = str(text)
    # Slice before splitting: a 5 MB cell must not be split into a million words first.
    one_line = " ".join(raw[: limit + 1].split())
    if len(raw) <= limit and len(one_line) <= limit:
        return one_line
    return one_line[: max(limit - len(ELLIPSIS), 0)] + ELLIPSIS


def shown(value: object, limit: int = LIMIT) -> str:
    """``repr(value)`` cut to ``limit`` characters ('yes', 'xxxx...'); repr escapes newlines,
    so the result is one line."""
    if isinstance(value, str) and len(value) > limit:
        value = value[:limit]  # repr of the head only: the rest is cut anyway
        return cut(repr(value)[: limit - len(ELLIPSIS)] + ELLIPSIS, limit)
    return cut(repr(value), limit)
