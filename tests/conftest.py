"""Said around the run: what the test setup installs (before it), and the fuzz suite's count
table (after it; tests/support.py FuzzTally), gathered from every pytest-xdist worker."""

import pytest
from support import FUZZ, setup_header


def pytest_report_header(config):
    return setup_header()


def pytest_sessionfinish(session):
    # in a pytest-xdist worker: hand the counts to the controller, which prints the table
    workeroutput = getattr(session.config, "workeroutput", None)
    if workeroutput is not None:
        workeroutput["fuzz"] = FUZZ.rows


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    FUZZ.merge(getattr(node, "workeroutput", {}).get("fuzz", {}))


def pytest_terminal_summary(terminalreporter):
    lines = FUZZ.table()
    if lines:
        terminalreporter.section("fuzz suite: inputs and kills")
        for line in lines:
            terminalreporter.write_line(line)
