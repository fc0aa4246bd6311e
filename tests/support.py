"""Shared test helpers."""


def interrupt_after(count: int):
    """An ``on_trial`` callback for run_session that acts as Ctrl-C after ``count`` trials."""
    seen = {"n": 0}

    def on_trial(i: int, n: int) -> None:
        seen["n"] += 1
        if seen["n"] == count:
            raise KeyboardInterrupt

    return on_trial


class FuzzTally:
    """What the fuzz tests tried and how each case ended, printed as one table at the end of
    the run (tests/conftest.py): cases tried, one-line errors, tracebacks, hangs, data lost."""

    OUTCOMES = ("one-line error", "traceback", "hang")

    def __init__(self) -> None:
        self.rows: dict[str, dict[str, int]] = {}

    def _row(self, kind: str) -> dict[str, int]:
        return self.rows.setdefault(kind, {"tried": 0, **dict.fromkeys(self.OUTCOMES, 0),
                                           "data lost": 0})

    def tried(self, kind: str, outcome: str | None = None) -> None:
        row = self._row(kind)
        row["tried"] += 1
        if outcome is not None:
            row[outcome] += 1

    def outcome_of(self, kind: str, returncode: int | None, stderr: str) -> str:
        """Classify a finished (or timed-out: returncode None) command and count it."""
        outcome = ("hang" if returncode is None else "traceback" if "Traceback" in stderr
                   else "one-line error")
        self.tried(kind, outcome)
        return outcome

    def lost(self, n: int, kind: str) -> None:
        self._row(kind)["data lost"] += n

    def table(self) -> list[str]:
        if not self.rows:
            return []
        cols = ["tried", *self.OUTCOMES, "data lost"]
        width = max(len(k) for k in self.rows) + 2
        lines = ["fuzz: " + "case".ljust(width) + "".join(c.rjust(16) for c in cols)]
        total = dict.fromkeys(cols, 0)
        for kind, row in sorted(self.rows.items()):
            lines.append("fuzz: " + kind.ljust(width) + "".join(str(row[c]).rjust(16) for c in cols))
            for c in cols:
                total[c] += row[c]
        lines.append("fuzz: " + "total".ljust(width) + "".join(str(total[c]).rjust(16) for c in cols))
        return lines


FUZZ = FuzzTally()
