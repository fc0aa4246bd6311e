"""``psychoclick warmup``: compile now what the first session of each protocol would compile.

The simulation is numba code, compiled on first use and cached on disk (``NUMBA_CACHE_DIR``,
else ``__pycache__`` next to psychoclick's sources): the first ``psychoclick run`` of a fresh
install spent 70 % of its time compiling (issue 27: 52 s against 17 s warm), the seed tree's
draws, the press, the click logic, the tactile features and the closed-loop kernel of each
controller setting it meets. ``warmup`` runs each of those once on one tiny trial, through
the code a session runs (:meth:`~psychoclick.device.simulated.SimulatedDevice.run_batch`), so
that their cache entries exist before the first session; ``tasks.py`` runs it at install. A
second warmup loads the cache and compiles nothing; tests/cli/test_warmup.py checks that a
session after a warmup needs nothing it did not load.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HELP = "compile the simulation for these protocols now (numba caches it), not in their first run"
EXAMPLES = """examples:
  psychoclick warmup
  psychoclick warmup my_study.yaml
"""

#: the protocols psychoclick ships (package data: psychoclick/protocols is protocols/)
SHIPPED = Path(__file__).resolve().parents[1] / "protocols"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("protocols", nargs="*", metavar="PROTOCOL",
                        help="protocol YAML files (default: the protocols psychoclick ships: "
                             "paper, paper_psychoclick_controller, ub_staircase, ub_threshold)")


def run(args: argparse.Namespace) -> int:
    from psychoclick.experiment.protocol import validate_file

    started = time.perf_counter()
    paths = [Path(p) for p in args.protocols] or sorted(SHIPPED.glob("*.yaml"))
    loaded = []
    for path in paths:
        resolved, errors, _ = validate_file(path)
        if errors:
            for line in errors:
                print(line, file=sys.stderr)
            print(f"psychoclick warmup: error: {path} is not a valid protocol "
                  f"(psychoclick validate {path})", file=sys.stderr)
            return 1
        loaded.append((path, resolved))
    print(f"compiling the simulation for {len(loaded)} protocol(s), once per install "
          f"(numba caches it on disk)", flush=True)
    done: set[str] = set()
    for path, resolved in loaded:
        for label, step in steps(resolved):
            if label in done:  # compiled for another protocol in this process
                continue
            done.add(label)
            t0 = time.perf_counter()
            print(f"  {path.name}: {label} ...", end="", flush=True)
            step()
            print(f" {time.perf_counter() - t0:.1f} s", flush=True)
    print(f"warmup done in {time.perf_counter() - started:.1f} s")
    return 0


def steps(resolved) -> list[tuple[str, object]]:
    """(label, function) for each compiled stage a session of ``resolved`` runs: the trial
    draws, then one trial of each kernel setting among its conditions on its simulated
    device (none when it runs on a real one). A label names what decides the compiled code,
    so a setting two protocols share is compiled once."""
    from psychoclick.device.simulated import SimulatedDevice
    from psychoclick.experiment.study import participant_normals, participants

    study = resolved.study()
    first = study.participant_ids[:1]
    out: list[tuple[str, object]] = [("trial draws", lambda: participant_normals(study, first))]
    if resolved.device_url is not None:
        return out
    device = resolved.device()
    if not isinstance(device, SimulatedDevice):  # a lab's backend: nothing of ours to compile
        return out
    person = participants(study, first)[0]
    labels: dict[str, object] = {}
    for spec in study.conditions.values():
        labels.setdefault(_label(spec), spec)
    for label, spec in labels.items():

        def one(spec=spec) -> None:
            device.reset(seed=0)
            device.run_batch([spec], [person.press], [0])

        out.append((label, one))
    return out


def _label(spec) -> str:
    """What a trial's compiled code depends on: the fidelity and the controller's switches."""
    if spec.open_loop:
        return f"one trial, {spec.fidelity}, open loop"
    c = spec.controller
    on = [name for name, flag in (("decoupling", c.decoupling),
                                  ("load compensation", c.load_compensation),
                                  ("computation delay", c.computation_delay),
                                  ("no anti-windup", not c.anti_windup)) if flag]
    return f"one trial, {spec.fidelity}, PI{''.join(' + ' + x for x in on)}"
