"""``psychoclick warmup`` (issue 27, item 6): a session after it compiles nothing."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from support import HANG_S

from psychoclick.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
PROTOCOLS = sorted(str(p) for p in (ROOT / "protocols").glob("*.yaml"))

# A fresh process: the warmup of the protocols, then one participant's session of each. Prints
# on its last line what the sessions dispatched that the warmup had not: each compiled
# function's signatures in memory (compiled, or loaded from numba's cache: counting
# compilations would see nothing once the cache is warm, whatever the warmup did).
PROBE = """
import gc, json, sys
from numba.core.dispatcher import Dispatcher
from psychoclick.cli.main import main

def dispatched():
    # a closure's cells tell the kernel variants apart (psychoclick.physics.kernel._batch_kernel)
    return {f"{d.py_func.__module__}.{d.py_func.__qualname__}"
            f"{[c.cell_contents for c in d.py_func.__closure__ or ()]}{sig}"
            for d in gc.get_objects() if isinstance(d, Dispatcher)
            and d.py_func.__module__.startswith("psychoclick") for sig in d.overloads}

out, protocols = sys.argv[1], sys.argv[2:]
assert main(["warmup"]) == 0  # the shipped protocols
warm = dispatched()
for protocol in protocols:
    assert main(["run", protocol, "--participants", "P01", "--no-rerun", "--out", out]) == 0
print("\\n" + json.dumps(sorted(dispatched() - warm)))
"""


def test_a_session_after_a_warmup_compiles_nothing(tmp_path):
    """Every shipped protocol, the adaptive one (trial by trial) included: the warmup (of
    the shipped protocols, by default) has compiled (or loaded) every kernel variant and
    compiled stage their sessions run."""
    out = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path), *PROTOCOLS],
                         capture_output=True, text=True, cwd=ROOT, timeout=HANG_S)
    assert out.returncode == 0, out.stderr
    text, _, last = out.stdout.rstrip("\n").rpartition("\n")
    assert json.loads(last) == [], text
    # one line per protocol's stage, a stage two protocols share once
    lines = text.splitlines()
    assert lines[0].startswith(f"compiling the simulation for {len(PROTOCOLS)} protocol(s)")
    stages = [line.split(": ", 1)[1].rsplit(" ...", 1)[0] for line in lines
              if line.startswith("  ") and " ... " in line]
    assert "trial draws" in stages and len(stages) == len(set(stages)), lines
    assert any(line.startswith("warmup done in ") for line in lines)


def test_an_invalid_protocol_is_refused_before_anything_is_compiled(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nparticipants: {count: 0}\n")
    assert main(["warmup", str(bad)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[-1] == (f"psychoclick warmup: error: {bad} is not a valid protocol "
                       f"(psychoclick validate {bad})")
