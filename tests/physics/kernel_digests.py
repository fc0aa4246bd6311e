"""sha256 digests of the closed-loop kernel's outputs over every setting of its switches.

    python tests/physics/kernel_digests.py [--write]   # print (or write kernel_digests.json)

A refactoring of ``psychoclick/physics/kernel.py`` that is meant to change no result (which
switches are compile-time constants, how the variants are built and dispatched) must leave
these digests as they are, bit for bit: ``test_kernel.py`` compares them with the pinned
``kernel_digests.json``. The traces are the serial float64 batch of 3 click-like trials
(finger, reversal, the drive switched off, one trial driven into saturation so that the
anti-windup acts) for each fidelity and each controller setting: 16 closed-loop settings of
(decoupling, load compensation, computation delay, anti-windup) and the 2 open-loop ones
(delay), 36 in all. The script also checks the other ways of calling the kernel (parallel,
float32 traces, a trace not kept) against these traces bit for bit, for every setting
(test_kernel.py does for one).

The digests hold for one CPU and one compiler: fused multiply-adds (``fastmath``'s
"contract") change the last bits of a trace on a CPU without FMA, and another LLVM may fuse
differently. So the file records the host CPU and the numba, llvmlite and numpy versions it
was made with, and the test compares only where those agree.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import sys
from pathlib import Path

import numpy as np

from psychoclick.physics import kernel
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.loop import kernel_arguments
from psychoclick.physics.plate import PlateParameters

PINS = Path(__file__).with_name("kernel_digests.json")
FIDELITIES = ("averaged", "carrier")


def host() -> dict:
    """What the digests depend on besides the code: the CPU and the compiler."""
    import llvmlite
    import llvmlite.binding as llvm
    import numba

    return {"cpu": llvm.get_host_cpu_name(), "features": llvm.get_host_cpu_features().flatten(),
            "numba": numba.__version__, "llvmlite": llvmlite.__version__,
            "numpy": np.__version__}


def settings() -> list[dict]:
    """The 18 switch settings per fidelity whose traces can differ (in open loop the
    controller's switches do nothing: run_batch drops them)."""
    out = []
    for closed_loop, decouple, load_comp, delay, anti_windup in itertools.product(
            (True, False), repeat=5):
        if not closed_loop and (decouple or load_comp or anti_windup):
            continue
        out.append(dict(closed_loop=closed_loop, decouple=decouple, load_comp=load_comp,
                        delay=delay, anti_windup=anti_windup))
    return out


def inputs(fidelity: str, n: int = 3, steps: int = 2600) -> tuple[tuple, dict]:
    rng = np.random.default_rng(4)
    cmd = np.zeros((n, steps, 4))
    cmd[:, 20:, 1] = 0.3
    cmd[:, 20:, 2] = 0.3
    cmd[:, 1500:, 1] = -0.3
    cmd[2, 300:900, 1] = 3.0  # beyond what 150 V drives: saturated, the anti-windup acts
    force = np.clip(rng.normal(0.7, 0.2, (n, steps)), 0, None)
    enable = np.ones((n, steps, 2), bool)
    enable[1, 2200:, :] = False
    return kernel_arguments(
        PlateParameters(), cmd, enable=enable, force_n=force, finger=FingerLoad(),
        drive_frequency_hz=np.array([34_200.0, 34_150.0, 34_260.0]), fidelity=fidelity)


def key(fidelity: str, s: dict) -> str:
    return fidelity + "".join(f" {k}={int(v)}" for k, v in s.items())


def digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def traces(fidelity: str, s: dict, **kw) -> tuple:
    a, kwargs = inputs(fidelity)
    return kernel.run_batch(*a, **{**kwargs, **s, **kw})


def digests() -> dict[str, str]:
    """Every setting's digest of the serial float64 (u, v) traces."""
    out = {}
    for fidelity in FIDELITIES:
        for s in settings():
            u, v = traces(fidelity, s, parallel=False)
            out[key(fidelity, s)] = digest(u, v)
    return out


def other_calls_agree(fidelity: str, s: dict) -> list[str]:
    """The parallel batch, float32 traces and each trace kept alone give the serial float64
    traces bit for bit (float32: those rounded); the problems found, if any."""
    u, v = traces(fidelity, s, parallel=False)
    problems = []
    pu, pv = traces(fidelity, s, parallel=True)
    if digest(pu, pv) != digest(u, v):
        problems.append("parallel")
    fu, fv = traces(fidelity, s, parallel=False, dtype=np.float32)
    if digest(fu, fv) != digest(u.astype(np.float32), v.astype(np.float32)):
        problems.append("float32")
    ou, none = traces(fidelity, s, parallel=True, keep_v=False)
    if none is not None or digest(ou) != digest(u):
        problems.append("u only")
    none, ov = traces(fidelity, s, parallel=False, keep_u=False)
    if none is not None or digest(ov) != digest(v):
        problems.append("v only")
    if traces(fidelity, s, parallel=False, keep_u=False, keep_v=False) != (None, None):
        problems.append("nothing kept")
    return problems


def main(argv: list[str]) -> int:
    table = {"host": host(), "digests": digests()}
    bad = {key(f, s): p for f in FIDELITIES for s in settings() if (p := other_calls_agree(f, s))}
    text = json.dumps(table, indent=1, sort_keys=True) + "\n"
    if "--write" in argv:
        PINS.write_text(text)
    else:
        sys.stdout.write(text)
    for k, p in bad.items():
        print(f"{k}: {', '.join(p)} differ from the serial float64 traces", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
