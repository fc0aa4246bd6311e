"""BIDS labels: the alphanumeric names of subjects, sessions and tasks.

A BIDS label is ``[a-zA-Z0-9]+``; psychoclick's names (``psychoclick/names.py``) may also
hold ``_`` and ``-``. A name that is already alphanumeric is its own label (``P01`` ->
``sub-P01``); another loses its ``_``/``-`` and, if that collides with a label already
taken (compared without case: ``sub-p01`` and ``sub-P01`` are one directory on macOS and
Windows), gets the smallest suffix ``x2``, ``x3``... that makes it unique. The mapping is
injective and the export records it (``participants.tsv``: ``source_id``), which is what
makes it reversible.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

_NOT_ALNUM = re.compile(r"[^A-Za-z0-9]")


def alphanumeric(name: str) -> str:
    """``name`` without its non-alphanumeric characters."""
    return _NOT_ALNUM.sub("", name)


def labels(names: Iterable[str]) -> dict[str, str]:
    """name -> unique BIDS label, for the distinct ``names`` in order. Alphanumeric names
    are placed first so that they always keep themselves as label."""
    names = list(dict.fromkeys(names))
    taken: set[str] = set()
    out: dict[str, str] = {}
    for name in sorted(names, key=lambda n: alphanumeric(n) != n):
        base = alphanumeric(name) or "x"
        label, k = base, 1
        while label.lower() in taken:
            k += 1
            label = f"{base}x{k}"
        taken.add(label.lower())
        out[name] = label
    return {n: out[n] for n in names}
