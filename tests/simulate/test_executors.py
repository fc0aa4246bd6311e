"""Executors (issue 16): the flag's grammar, and a real ``distributed.LocalCluster`` (2
worker processes on 127.0.0.1, started here) giving the numbers of the local pool, even
when a worker dies mid-run; a scheduler that does not answer is one line, exit 1."""

from __future__ import annotations

import argparse
import os
import socket
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from support import HANG_S

from psychoclick.errors import ParameterError
from psychoclick.simulate.executors import (
    ExecutorError,
    ExecutorSpec,
    choose,
    executor_argument,
    local,
    open_executor,
    parse_executor,
)
from psychoclick.simulate.pool import map_chunks

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(("text", "spec"), [
    ("local", ExecutorSpec(kind="local", workers=2)),
    ("local:1", ExecutorSpec(kind="local", workers=1)),
    ("local:8", ExecutorSpec(kind="local", workers=8)),
    ("dask-local:2", ExecutorSpec(kind="dask-local", workers=2)),
    ("dask-local", ExecutorSpec(kind="dask-local", workers=2)),
    ("tcp://127.0.0.1:8786", ExecutorSpec(kind="dask", address="tcp://127.0.0.1:8786")),
    ("tcp://node-3.cluster:8786", ExecutorSpec(kind="dask", address="tcp://node-3.cluster:8786")),
    ("tcp://[::1]:8786", ExecutorSpec(kind="dask", address="tcp://[::1]:8786")),
])
def test_flag_values_parse_to_frozen_specs(text, spec):
    got = parse_executor(text)
    assert got == spec
    assert parse_executor(str(got)) == got  # str() is the flag value again
    with pytest.raises(AttributeError):
        got.workers = 3  # frozen


@pytest.mark.parametrize("text", ["", "local:0", "local:65", "local:x", "local:-1", "dask",
                                  "dask-local:0", "ray://x:1", "tcp://", "tcp://host",
                                  "tcp://host:0", "tcp://host:70000", "tcp://a b:1",
                                  "tcp://host:1/path"])
def test_bad_flag_values_are_usage_errors_naming_the_forms(text):
    with pytest.raises(ParameterError):
        parse_executor(text)
    with pytest.raises(argparse.ArgumentTypeError):
        executor_argument(text)


def test_workers_is_a_synonym_of_local():
    assert choose(None, None) == local(2)
    assert choose(None, 3) == local(3)
    assert choose(parse_executor("dask-local:2"), None).kind == "dask-local"
    with pytest.raises(ParameterError, match="synonym"):
        choose(parse_executor("dask-local:2"), 3)


# --- a real LocalCluster -----------------------------------------------------------------


def _chunk(k: int, n: int) -> np.ndarray:
    """A chunk whose result depends only on its arguments (as a replication on its seed)."""
    return np.random.default_rng([k, n]).standard_normal(n)


def _chunk_that_kills_its_worker_once(marker: str, k: int, n: int) -> np.ndarray:
    # the first attempt of chunk 1 kills the worker process it runs on, as an out-of-memory
    # kill or a lost node would; the scheduler reruns it elsewhere
    if k == 1 and not os.path.exists(marker):
        with open(marker, "w") as f:
            f.write(str(os.getpid()))
        os._exit(1)
    return _chunk(k, n)


def _listening(*pids: int) -> set[str]:
    """The addresses the processes listen on (scheduler and nannies run in this one)."""
    import psutil

    out = set()
    for pid in pids:
        proc = psutil.Process(pid)
        conns = getattr(proc, "net_connections", proc.connections)(kind="inet")
        out |= {c.laddr.ip for c in conns if c.status == psutil.CONN_LISTEN}
    return out


@pytest.fixture(scope="module")
def dask_local():
    """One dask-local:2 executor for the module: a LocalCluster of two worker processes,
    every socket of it listening on 127.0.0.1 only, closed at the end."""
    import cloudpickle

    # the test functions travel by value: the workers cannot import this test module
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    spec = parse_executor("dask-local:2")
    with open_executor(spec) as ex:
        assert ex.parallelism == 2
        addresses = list(ex._client.scheduler_info()["workers"])
        assert addresses and all(a.startswith("tcp://127.0.0.1:") for a in addresses)
        assert _listening(os.getpid(), *ex._client.run(os.getpid).values()) == {"127.0.0.1"}
        yield ex
    cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def test_dask_local_equals_local_whatever_the_chunks(dask_local):
    chunks = [(k, 3 + k % 4) for k in range(9)]
    expected = [_chunk(*c) for c in chunks]
    seen = []
    got = map_chunks(_chunk, chunks, executor=dask_local, sizes=[n for _, n in chunks],
                     progress=seen.append)
    assert all(np.array_equal(a, b) for a, b in zip(got, expected, strict=True))
    assert sorted(seen) == sorted(n for _, n in chunks)  # one call per completed chunk


def test_the_bank_and_the_power_table_are_identical_on_dask_and_local(dask_local):
    from psychoclick.simulate.calibration import build_bank, paper_study
    from psychoclick.simulate.power import PowerSettings, power

    study = paper_study()
    inline = build_bank(study, 3, 5, workers=1)
    on_dask = build_bank(study, 3, 5, executor=dask_local, chunk_size=1)
    for field in ("z", "stim_n", "u", "cond", "analysed"):
        assert np.array_equal(getattr(inline, field), getattr(on_dask, field)), field
    settings = PowerSettings(participants=(3, 4), replicates=3, seed=5)
    a = power([({}, study)], settings, executor=local(1))
    b = power([({}, study)], settings, executor=dask_local)
    assert a.table.equals(b.table)
    assert a.summary == b.summary


def test_a_worker_killed_mid_run_is_retried_with_the_same_result(dask_local, tmp_path):
    from functools import partial

    marker = tmp_path / "killed"
    chunks = [(k, 4) for k in range(4)]
    fn = partial(_chunk_that_kills_its_worker_once, str(marker))
    got = map_chunks(fn, chunks, executor=dask_local, sizes=[4] * 4)
    assert marker.exists()  # a worker did die
    assert all(np.array_equal(a, _chunk(*c)) for a, c in zip(got, chunks, strict=True))


def test_a_local_process_killed_mid_run_is_retried_with_the_same_result(tmp_path):
    from functools import partial

    marker = tmp_path / "killed"
    chunks = [(k, 4) for k in range(4)]
    fn = partial(_chunk_that_kills_its_worker_once, str(marker))
    got = map_chunks(fn, chunks, executor=parse_executor("local:2"), sizes=[4] * 4)
    assert marker.exists()
    assert all(np.array_equal(a, _chunk(*c)) for a, c in zip(got, chunks, strict=True))


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_scheduler_that_does_not_answer_is_one_line_within_seconds(tmp_path, capsys):
    from psychoclick.cli.main import main

    address = f"tcp://127.0.0.1:{_closed_port()}"
    t0 = time.perf_counter()
    code = main(["replicate", str(ROOT / "protocols" / "paper.yaml"), "--replicates", "2",
                 "--executor", address, "--out", str(tmp_path / "out")])
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert code == 1
    assert err.count("\n") == 1, err
    assert err.startswith(f"psychoclick replicate: error: cannot reach the Dask scheduler at "
                          f"{address} within 5 s")
    # not a speed test: the 5 s is the message's, and open_executor's timeout is checked
    # below (0.5 s); this bound only catches a command that never gave up
    assert elapsed < HANG_S
    assert not (tmp_path / "out").exists()  # nothing written


def test_open_executor_raises_executor_error_for_a_closed_port():
    spec = ExecutorSpec(kind="dask", address=f"tcp://127.0.0.1:{_closed_port()}",
                        connect_timeout_s=0.5)
    with pytest.raises(ExecutorError, match="within 0.5 s"):
        open_executor(spec)
