"""Whole sessions against the firmware, as a lab runs them:

* ``psychoclick run protocols/paper.yaml --device URL --no-rerun`` against the host build
  gives the trials.csv of an in-process run with the same seed: every event, flag and
  response identical, the float features within float32 rounding (the largest difference
  of each column is printed), the traces within float32 rounding;
* a short protocol (one participant, the three conditions, two repetitions) against the
  STM32F405 build under QEMU gives the same rows, and its rows and traces are the host
  build's bit for bit (one C core, IEEE arithmetic without fused multiply-add on both).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from firmware.test_faults import same_rows

from psychoclick.session.verify import verify

#: hang guards far from the normal run times (in-process ~20 s, through the firmware ~30 s,
#: under QEMU ~1-3 min on a loaded 2-core machine)
SESSION_TIMEOUT_S = 1800

SHORT = """name: short
seed: 5
participants: {count: 1}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 2, order: random}
"""


def _run(protocol, out, device=None) -> Path:
    cmd = [sys.executable, "-m", "psychoclick", "run", str(protocol), "--no-rerun", "--out",
           str(out)]
    if device:
        cmd += ["--device", device]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=SESSION_TIMEOUT_S)
    assert r.returncode == 0, r.stderr[-3000:]
    (session,) = out.glob("*-*")
    return session


def same_traces(a, b, *, exact: bool = False) -> dict:
    ta, tb = pd.read_parquet(a / "traces.parquet"), pd.read_parquet(b / "traces.parquet")
    assert list(ta.columns) == list(tb.columns) and len(ta) == len(tb)
    worst = {}
    for c in ta.columns:
        x, y = ta[c].to_numpy(), tb[c].to_numpy()
        if exact or x.dtype.kind != "f" or c in ("t_s", "force_n") or c.startswith("ref_"):
            assert np.array_equal(x, y), c
        else:
            scale = float(np.abs(y).max())
            d = float(np.abs(x.astype(np.float64) - y).max())
            assert d <= 2e-5 * scale, (c, d, scale)
            worst[c] = d
    return worst


def test_the_paper_study_through_the_host_firmware_equals_in_process(firmwares, tmp_path):
    fw = firmwares("host", speed="max", fresh=True)
    reference = _run("protocols/paper.yaml", tmp_path / "ref")
    session = _run("protocols/paper.yaml", tmp_path / "fw", device=fw.url)
    worst = same_rows(session, reference)
    print("largest |difference| per float column of trials.csv:",
          {k: f"{v:.2e}" for k, v in worst.items() if v})
    print("largest |difference| per trace column:",
          {k: f"{v:.2e}" for k, v in same_traces(session, reference).items()})
    assert len(pd.read_csv(session / "trials.csv")) == 330
    assert verify(session).ok


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    f = tmp_path_factory.mktemp("p") / "short.yaml"
    f.write_text(SHORT)
    return f


def test_a_short_protocol_on_the_stm32f405_build_under_qemu(qemu_fw, firmwares, short, tmp_path):
    from psychoclick.device import firmware

    qemu, diag = qemu_fw, qemu_fw.diag
    host = firmwares("host", speed="max")
    print(firmware.size_report())
    reference = _run(short, tmp_path / "ref")
    on_qemu = _run(short, tmp_path / "qemu", device=qemu.url)
    on_host = _run(short, tmp_path / "host", device=host.url)
    assert len(pd.read_csv(on_qemu / "trials.csv")) == 6
    same_rows(on_qemu, reference)
    same_traces(on_qemu, reference)
    # the Cortex-M4 build computes what the host build computes, to the bit
    a, b = pd.read_csv(on_qemu / "trials.csv"), pd.read_csv(on_host / "trials.csv")
    cols = [c for c in a.columns
            if not c.startswith("wall_") and c not in ("session", "row_sha256")]
    pd.testing.assert_frame_equal(a[cols], b[cols])
    same_traces(on_qemu, on_host, exact=True)
    # the debug console: one line of the tick's figures per trial
    lines = [line for line in diag.read_text().splitlines() if line.startswith("trial ")]
    assert len(lines) >= 6 and all("instructions" in line for line in lines)
    print("\n".join(lines))
