"""The one rule for names that become parts of file names and table keys: participant ids,
condition names, adaptive procedure names and the protocol name.

A session directory is named after the protocol, a trace file after the participant, and
every trials.csv row carries the condition, so a name must be safe as a path component on
every platform: 1 to 32 ASCII letters, digits, ``_`` or ``-``, starting with a letter or a
digit (no ``.``, ``/``, spaces, ``@``). Parametric levels are named ``NAME@LEVEL`` by
psychoclick itself; those generated names are the one exception.

Only ``re`` is imported, so the session runner and the command line can share the rule.
"""

from __future__ import annotations

import re

IDENTIFIER_PATTERN = r"[A-Za-z0-9][A-Za-z0-9_-]{0,31}"
IDENTIFIER = re.compile(IDENTIFIER_PATTERN)
IDENTIFIER_RULE = "1 to 32 letters, digits, '_' or '-', starting with a letter or digit"


def identifier_problem(kind: str, value: object) -> str | None:
    """Why ``value`` is not a valid ``kind`` ("participant id", "condition name", ...),
    without the value itself; None if it is valid."""
    if not isinstance(value, str):
        return f"{kind} must be text ({IDENTIFIER_RULE})"
    if IDENTIFIER.fullmatch(value) is None:
        return f"{kind} must be {IDENTIFIER_RULE}"
    return None


def check_identifier(kind: str, value: object) -> str:
    """``value`` if it is a valid ``kind``, else ValueError naming the rule and the value."""
    problem = identifier_problem(kind, value)
    if problem is not None:
        shown = repr(value) if len(repr(value)) <= 60 else repr(value)[:57] + "..."
        raise ValueError(f"{problem} (got {shown})")
    return value  # type: ignore[return-value]


def default_participant_ids(count: int) -> list[str]:
    """The ids of ``participants: {count: N}``: P01, P02, ... (P100 past 99)."""
    return [f"P{i:02d}" for i in range(1, count + 1)]
