"""The fuzz suite's count table, printed after the run (tests/support.py FuzzTally)."""

from support import FUZZ


def pytest_terminal_summary(terminalreporter):
    lines = FUZZ.table()
    if lines:
        terminalreporter.section("fuzz suite: inputs and kills")
        for line in lines:
            terminalreporter.write_line(line)
