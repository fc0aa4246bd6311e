"""The firmware's frame decoder and state machine under 10^6 random and mutated frames
(firmware/host/fuzz.c, a seeded generator) built with ASan and UBSan: no crash, no hang, no
out-of-bounds access or undefined behaviour, every frame the device sends well formed, and
the documented answer (ACK, HEARTBEAT, HELLO_INFO, SUMMARY, each ERROR's code) to each."""

from __future__ import annotations

import re
import subprocess

from support import FUZZ

FRAMES = 1_000_000
SEED = 2020
#: a hang guard far from the normal run (~1 min under the sanitizers on a loaded 2-core machine)
TIMEOUT_S = 1800


def test_a_million_frames_get_their_documented_answers(built):
    exe = built("fuzz")
    r = subprocess.run([str(exe), str(FRAMES), str(SEED)], capture_output=True, text=True,
                       timeout=TIMEOUT_S)
    print(r.stdout)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "ERROR: AddressSanitizer" not in r.stderr and "runtime error" not in r.stderr
    frames = int(re.search(r"(\d+) frames in", r.stdout).group(1))
    assert frames >= FRAMES
    total = re.search(r"total (\d+) cases, (\d+) with the documented answer, (\d+) wrong, "
                      r"(\d+) malformed", r.stdout)
    cases, documented, wrong, malformed = map(int, total.groups())
    assert wrong == 0 and malformed == 0 and documented == cases
    for name, tried, answered in re.findall(r"fuzz-frames: (.+?)\s+(\d+) tried\s+(\d+) "
                                            r"documented", r.stdout):
        # the tally's "one-line error" column: frames that got their documented answer
        FUZZ.merge({f"firmware frames: {name}": {"tried": int(tried),
                                                  "one-line error": int(answered)}})
        assert int(tried) > 0, f"the fuzzer tried no {name!r} case"
