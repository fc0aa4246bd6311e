"""Argument types shared by the command modules (standard library only).

Each type turns a bad value into argparse's usage error (exit 2, ``argument --x: ...``)
before any work starts: a NaN or an infinity passes ``float()`` and every ``<`` test
against it is false, so a range check written as ``if v < low: error`` would let it through
into the simulation. The bounds of a count keep a typo (``--replicates 10000000``) from
filling the memory; the command's help states each bound.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

#: the bounds of the simulation counts (replicate, calibrate): 100000 replications of the
#: paper's study are about 1 GB of simulated trials; a process per core, 64 cores at most
MAX_REPLICATES = 100_000
MAX_WORKERS = 64


def positive_int(text: str) -> int:
    """An integer >= 1 (replications, workers, ...), as a usage error otherwise."""
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 (got {v})")
    return v


def int_in(low: int, high: int, name: str = "integer") -> Callable[[str], int]:
    """The type of an integer in [low, high]; ``name`` is what argparse's "invalid NAME
    value" message calls it."""

    def parse(text: str) -> int:
        v = int(text)
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"must be in [{low}, {high}] (got {v})")
        return v

    parse.__name__ = name
    return parse


#: --replicates and --workers of the simulating commands
replicates = int_in(1, MAX_REPLICATES, "replicates")
workers = int_in(1, MAX_WORKERS, "workers")


def seed(text: str) -> int:
    """A seed: an integer in [0, 2**63) (psychoclick.seedtree.SEED_LIMIT, the one range)."""
    from psychoclick.seeds import SEED_LIMIT, SEED_RULE

    v = int(text)
    if not 0 <= v < SEED_LIMIT:
        raise argparse.ArgumentTypeError(f"must be {SEED_RULE} (got {v})")
    return v


def finite_float(text: str) -> float:
    """A finite number (no NaN, no infinity)."""
    v = float(text)
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number (got {text})")
    return v


def positive_float(text: str) -> float:
    """A finite number > 0."""
    v = finite_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0 (got {v:g})")
    return v


def nonnegative_float(text: str) -> float:
    """A finite number >= 0."""
    v = finite_float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (got {v:g})")
    return v


def float_in(low: float, high: float, *, low_open: bool = False,
             name: str = "number") -> Callable[[str], float]:
    """The type of a finite number in [low, high], or (low, high] with ``low_open``: a
    physical range, e.g. a force the sensor can measure."""

    def parse(text: str) -> float:
        v = finite_float(text)
        if v > high or v < low or (low_open and v == low):
            interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"
            raise argparse.ArgumentTypeError(f"must be in {interval} (got {v:g})")
        return v

    parse.__name__ = name
    return parse


def executor_help(default: str = "local:2") -> str:
    """The help of --executor (power, replicate, calibrate)."""
    return ("where the replications run: local:N (N processes on this machine), dask-local:N "
            "(a Dask LocalCluster of N worker processes on 127.0.0.1) or tcp://HOST:PORT (a "
            "running Dask scheduler whose workers have psychoclick); the results are identical "
            f"on each (default: {default})")


def executor(text: str):
    """--executor's type, parsed by :mod:`psychoclick.simulate.executors` (standard library
    only, so parsing stays light)."""
    from psychoclick.simulate.executors import executor_argument

    return executor_argument(text)
