"""The hash chain over trials.csv: a recorded row cannot be changed into another valid one.

Like git's objects, a row is its hash: the last column of every row, ``row_sha256``, is

    h[0] = sha256(GENESIS + header line)
    h[i] = sha256(h[i-1] + body[i])

where ``body[i]`` is row i's line up to its last comma (every other cell, exactly as
written), so each row's hash seals that row and every row before it. The writer computes
it as it appends the row (one write, one fsync: a row and its hash are never apart), and
``session.json`` records ``{"rows": n, "head_sha256": h[n]}`` at each state change of the
session (:func:`record`), so rows removed from the end of what a state change saw are found
too.

What this proves, and what not: a row edited by hand (a flipped response), a row deleted or
inserted, or rows reordered break the chain at the first such row, and no psychoclick
command ever re-hashes a row it did not just write: ``verify`` fails, ``--resume`` refuses,
naming that row. It is not a signature: someone who recomputes every later hash and
session.json by hand can forge a record; the chain guards against accidents and tools,
which is what a lab's record needs (a signature would need a key the lab keeps).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

CHAIN_COLUMN = "row_sha256"
GENESIS = b"psychoclick trials.csv hash chain\n"
_HEX = frozenset(b"0123456789abcdef")
HASH_CHARS = 64


def genesis(header_line: bytes) -> bytes:
    """h[0]: the hash of the header line (its bytes, the newline included)."""
    return hashlib.sha256(GENESIS + header_line).digest()


def link(previous: bytes, body: bytes) -> bytes:
    """h[i] from h[i-1] and the row's body (its cells up to and including the last comma)."""
    return hashlib.sha256(previous + body).digest()


def sealed_line(previous: bytes, body: bytes) -> tuple[bytes, bytes]:
    """(the row's line to write, its hash) for a body ending with the comma before
    ``row_sha256``."""
    digest = link(previous, body)
    return body + digest.hex().encode("ascii") + b"\n", digest


@dataclass(frozen=True, kw_only=True)
class ChainCheck:
    """What :func:`check` found in trials.csv's bytes.

    ``heads[k]`` is h[k], the hash after the first k rows (``heads[0]`` the header's), for
    the rows that verify. ``first_bad`` is the 1-based line number of the first row that
    does not (None if all do); ``torn``: the last line has no newline (a row cut while it
    was written: never recorded)."""

    header: bytes | None
    heads: tuple[bytes, ...]
    first_bad: int | None
    torn: bool

    @property
    def rows(self) -> int:
        """Rows that verify (from the first, without a gap)."""
        return max(len(self.heads) - 1, 0)

    @property
    def head(self) -> bytes | None:
        return self.heads[-1] if self.heads else None


def check(data: bytes) -> ChainCheck:
    """Verify every row of trials.csv's bytes against the chain. Never raises."""
    lines = data.split(b"\n")
    torn = bool(lines[-1])
    complete = lines[:-1]  # the last element is b"" after a final newline, else torn
    if not complete:
        return ChainCheck(header=None, heads=(), first_bad=None, torn=torn)
    header = complete[0] + b"\n"
    heads = [genesis(header)]
    first_bad = None
    for number, line in enumerate(complete[1:], start=2):
        body, digest = line[:-HASH_CHARS], line[-HASH_CHARS:]
        if (len(line) <= HASH_CHARS or not body.endswith(b",") or not set(digest) <= _HEX
                or link(heads[-1], body).hex().encode("ascii") != digest):
            first_bad = number
            break
        heads.append(bytes.fromhex(digest.decode("ascii")))
    return ChainCheck(header=header, heads=tuple(heads), first_bad=first_bad, torn=torn)


def record(result: ChainCheck) -> dict:
    """What session.json keeps of the chain at a state change."""
    return {"rows": result.rows, "head_sha256": (result.head or b"").hex()}
