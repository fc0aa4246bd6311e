"""Where the chunks of a simulation run: processes on this machine, or a Dask cluster.

One flag value names the executor (``--executor`` of ``power``, ``replicate`` and
``calibrate``):

* ``local[:N]``: N processes on this machine (default 2; ``local:1`` runs in the calling
  process), a forkserver pool;
* ``dask-local[:N]``: a ``distributed.LocalCluster`` of N single-threaded worker
  processes bound to 127.0.0.1 (default 2), started for the run and closed after it;
* ``tcp://HOST:PORT``: an existing Dask scheduler (``dask scheduler``, dask-jobqueue...)
  whose workers have psychoclick installed; the run connects, and closes only its client.

:func:`parse_executor` turns the value into a frozen :class:`ExecutorSpec`;
:func:`open_executor` turns a spec into an :class:`Executor`, a context manager whose
``map(fn, chunks)`` returns ``[fn(*args) for args in chunks]`` in chunk order, whatever
order the chunks complete in. A chunk is a pure function of its arguments (each
replication depends only on its own seed), so the results are bit-identical on every
executor, for any number of workers and any chunking.

Failures. A chunk whose worker dies is run again on another worker: Dask's scheduler
reschedules the task of a lost worker (up to ``distributed.scheduler.allowed-failures``
workers, 3 by default) and the local pool resubmits the chunks that had not completed
when a process died (``retries`` times). A chunk that raises is retried ``retries`` times
(Dask's ``retries=``; locally it is re-raised at once: the same arguments on the same
machine raise again). A scheduler that does not answer within ``connect_timeout_s`` is one
line, :class:`ExecutorError`.

Standard library only at module level: the command modules parse ``--executor`` with
:func:`executor_argument` before they import numpy; Dask is imported when a Dask executor
opens (``pip install "psychoclick[cluster]"``).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import multiprocessing
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

from psychoclick.errors import ParameterError, PsychoclickError

T = TypeVar("T")

KINDS = ("local", "dask-local", "dask")
#: processes of ``local`` and ``dask-local`` without a count: the default of --workers
DEFAULT_WORKERS = 2
#: at most this many processes on one machine (what --workers allows)
MAX_WORKERS = 64
#: chunks are sized for this many workers on a scheduler whose size is not known yet
DEFAULT_CLUSTER_PARALLELISM = 16
FLAG_FORMS = "local[:N], dask-local[:N] or tcp://HOST:PORT"

_ADDRESS = re.compile(r"tcp://(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(?P<port>[0-9]{1,5})")


class ExecutorError(PsychoclickError, RuntimeError):
    """An executor cannot be started or reached, or lost a chunk for good."""


@dataclass(frozen=True, kw_only=True)
class ExecutorSpec:
    """What ``--executor`` names; opening it is :func:`open_executor`.

    ``kind``: "local" (processes here), "dask-local" (a LocalCluster started for the run)
    or "dask" (the scheduler at ``address``); ``workers``: processes of the first two;
    ``retries``: re-runs of a chunk that raised or whose worker died (local pool; Dask's
    ``retries=``); ``connect_timeout_s``: how long a scheduler may take to answer;
    ``workers_timeout_s``: how long a scheduler may have no worker before the run fails.
    """

    kind: str
    workers: int | None = None
    address: str | None = None
    retries: int = 2
    connect_timeout_s: float = 5.0
    workers_timeout_s: float = 60.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ParameterError(f"'kind' must be one of {KINDS} (got kind={self.kind!r})")
        if self.kind == "dask":
            if self.address is None or not _ADDRESS.fullmatch(self.address):
                raise ParameterError(f"'address' must be tcp://HOST:PORT for kind='dask' "
                                     f"(got address={self.address!r})")
            if self.workers is not None:
                raise ParameterError(f"'workers' is the scheduler's business for kind='dask' "
                                     f"(got workers={self.workers})")
        else:
            if self.address is not None:
                raise ParameterError(f"'address' is only for kind='dask' "
                                     f"(got kind={self.kind!r}, address={self.address!r})")
            if self.workers is None or not 1 <= self.workers <= MAX_WORKERS:
                raise ParameterError(f"'workers' must be in [1, {MAX_WORKERS}] for "
                                     f"kind={self.kind!r} (got workers={self.workers})")
        if self.retries < 0:
            raise ParameterError(f"'retries' must be >= 0 (got retries={self.retries})")
        if not self.connect_timeout_s > 0 or not self.workers_timeout_s > 0:
            raise ParameterError(f"'connect_timeout_s' and 'workers_timeout_s' must be > 0 "
                                 f"(got connect_timeout_s={self.connect_timeout_s}, "
                                 f"workers_timeout_s={self.workers_timeout_s})")

    def __str__(self) -> str:
        """The flag value that names this executor."""
        return self.address if self.kind == "dask" else f"{self.kind}:{self.workers}"

    @property
    def inline(self) -> bool:
        """Whether chunks run in the calling process (``local:1``): no pool at all."""
        return self.kind == "local" and self.workers == 1

    @property
    def parallelism(self) -> int:
        """How many chunks run at once, as far as the spec knows (a scheduler's real size is
        :attr:`Executor.parallelism` once connected)."""
        return self.workers if self.workers is not None else DEFAULT_CLUSTER_PARALLELISM


def local(workers: int = DEFAULT_WORKERS) -> ExecutorSpec:
    """``local:workers``: what ``--workers N`` means."""
    return ExecutorSpec(kind="local", workers=workers)


def parse_executor(text: str) -> ExecutorSpec:
    """The spec of a flag value (module docstring); ParameterError, naming the accepted
    forms, for anything else."""
    value = text.strip()
    if value.startswith("tcp://"):
        m = _ADDRESS.fullmatch(value)
        if not m or not 1 <= int(m["port"]) <= 65535:
            raise ParameterError(f"a scheduler address is tcp://HOST:PORT with a port in "
                                 f"[1, 65535] (got {text!r})")
        return ExecutorSpec(kind="dask", address=value)
    kind, sep, count = value.partition(":")
    if kind not in ("local", "dask-local"):
        raise ParameterError(f"must be {FLAG_FORMS} (got {text!r})")
    if not sep:
        return ExecutorSpec(kind=kind, workers=DEFAULT_WORKERS)
    if not count.isdigit() or not 1 <= int(count) <= MAX_WORKERS:
        raise ParameterError(f"the number of {kind} workers must be an integer in "
                             f"[1, {MAX_WORKERS}] (got {text!r})")
    return ExecutorSpec(kind=kind, workers=int(count))


def executor_argument(text: str) -> ExecutorSpec:
    """:func:`parse_executor` as an argparse type (a bad value is a usage error)."""
    try:
        return parse_executor(text)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def choose(executor: ExecutorSpec | None, workers: int | None) -> ExecutorSpec:
    """The executor of a command that has ``--executor`` and its older synonym
    ``--workers N`` (= ``local:N``): at most one of them, else ``local:2``."""
    if executor is not None and workers is not None:
        raise ParameterError(f"--workers {workers} is a synonym of --executor local:{workers}: "
                             f"give one of them (got --executor {executor} too)")
    if executor is not None:
        return executor
    return local(DEFAULT_WORKERS if workers is None else workers)


class Executor(Protocol):
    """An open executor: run chunks, then close (it is a context manager)."""

    spec: ExecutorSpec

    @property
    def parallelism(self) -> int:
        """How many chunks run at once."""
        ...

    @property
    def inline(self) -> bool:
        """Whether chunks run in the calling process."""
        ...

    def map(self, fn: Callable[..., T], chunks: Sequence[tuple[Any, ...]], *,
            sizes: Sequence[int], progress: Callable[[int], None] | None = None) -> list[T]:
        """``[fn(*args) for args in chunks]`` in chunk order; ``progress(sizes[k])`` as
        chunk k completes."""
        ...

    def close(self) -> None: ...

    def __enter__(self) -> Executor: ...

    def __exit__(self, *exc: object) -> None: ...


class _Closing:
    inline = False

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _init_worker() -> None:
    import numba

    numba.set_num_threads(1)


def run_chunk(fn: Callable[..., T], args: tuple[Any, ...]) -> T:
    """One chunk on a Dask worker: compiled code on one thread, as in the local pool (the
    worker processes already use the cores)."""
    _init_worker()
    return fn(*args)


class InlineExecutor(_Closing):
    """``local:1``: every chunk in the calling process, in order."""

    inline = True

    def __init__(self, spec: ExecutorSpec):
        self.spec = spec

    @property
    def parallelism(self) -> int:
        return 1

    def map(self, fn, chunks, *, sizes, progress=None):
        out = []
        for args, n in zip(chunks, sizes, strict=True):
            out.append(fn(*args))
            if progress:
                progress(n)
        return out

    def close(self) -> None:
        pass


class ProcessExecutor(_Closing):
    """``local:N``: a pool of N processes started from a forkserver that has imported
    psychoclick once, never by forking the caller (once numba's OpenMP threads have run a
    kernel, fork() is unsafe; a calling script needs the ``if __name__ == "__main__":``
    guard). The pool starts at the first map and serves every map until closed."""

    def __init__(self, spec: ExecutorSpec):
        self.spec = spec
        self._pool = None

    @property
    def parallelism(self) -> int:
        return self.spec.workers

    def _open(self):
        from concurrent.futures import ProcessPoolExecutor

        if self._pool is None:
            ctx = multiprocessing.get_context("forkserver")
            # no effect if the server already runs; the workers then import psychoclick
            ctx.set_forkserver_preload(["psychoclick.simulate.calibration"])
            self._pool = ProcessPoolExecutor(max_workers=self.spec.workers, mp_context=ctx,
                                             initializer=_init_worker)
        return self._pool

    def map(self, fn, chunks, *, sizes, progress=None):
        from concurrent.futures import as_completed
        from concurrent.futures.process import BrokenProcessPool

        results: dict[int, Any] = {}
        pending = list(range(len(chunks)))
        for attempt in range(self.spec.retries + 1):
            pool = self._open()
            futures = {pool.submit(fn, *chunks[k]): k for k in pending}
            try:
                for fut in as_completed(futures):
                    k = futures[fut]
                    results[k] = fut.result()
                    if progress:
                        progress(sizes[k])
                break
            except BrokenProcessPool as exc:
                # a process died (killed, out of memory): the chunks that had not completed
                # run again in a new pool; those that had keep their results
                self.close()
                pending = [k for k in pending if k not in results]
                if attempt == self.spec.retries:
                    raise ExecutorError(f"{len(pending)} chunk(s) lost a worker process "
                                        f"{self.spec.retries + 1} times on --executor "
                                        f"{self.spec}") from exc
        return [results[k] for k in range(len(chunks))]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


class DaskExecutor(_Closing):
    """``dask-local:N`` or ``tcp://HOST:PORT``: a Dask client, on a LocalCluster it starts
    (and closes) or on the scheduler at the address (whose cluster it leaves running)."""

    def __init__(self, spec: ExecutorSpec):
        self.spec = spec
        try:
            import distributed
        except ImportError as exc:
            raise ExecutorError(f"--executor {spec} needs Dask: pip install "
                                f"'psychoclick[cluster]' ({_one_line(exc)})") from exc
        self._stack = contextlib.ExitStack()
        try:
            if spec.kind == "dask-local":
                # bound to the loopback interface only: nothing outside this machine can
                # reach the scheduler or the workers. No dashboard; the scheduler's own
                # HTTP endpoint (health, metrics) on a free loopback port, not on 8787,
                # which another cluster may hold
                cluster = distributed.LocalCluster(
                    n_workers=spec.workers, threads_per_worker=1, processes=True,
                    host="127.0.0.1", dashboard_address=None, silence_logs=logging.ERROR,
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
                self._stack.callback(cluster.close)
                address = cluster
            else:
                address = spec.address
            try:
                self._client = distributed.Client(address, timeout=spec.connect_timeout_s,
                                                  set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise ExecutorError(f"cannot reach the Dask scheduler at {spec} within "
                                    f"{spec.connect_timeout_s:g} s ({_one_line(exc)})") from exc
            self._stack.callback(self._client.close)
            try:
                self._client.wait_for_workers(1, timeout=spec.workers_timeout_s)
            except (OSError, TimeoutError) as exc:
                raise ExecutorError(f"the Dask scheduler at {spec} has no worker after "
                                    f"{spec.workers_timeout_s:g} s (start some with: dask "
                                    f"worker {spec})") from exc
        except BaseException:
            self._stack.close()
            raise

    @property
    def parallelism(self) -> int:
        return max(sum(self._client.nthreads().values()), 1)

    def map(self, fn, chunks, *, sizes, progress=None):
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        if not chunks:
            return []
        # pure=False: every chunk is its own task, even with equal arguments
        futures = self._client.map(run_chunk, [fn] * len(chunks), list(chunks),
                                   retries=self.spec.retries, pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        results: dict[int, Any] = {}
        try:
            # the client is not the default one: as_completed needs its loop
            for fut in as_completed(futures, loop=self._client.loop):
                k = index[fut.key]
                results[k] = fut.result()
                if progress:
                    progress(sizes[k])
        except KilledWorker as exc:
            raise ExecutorError(f"a chunk killed every worker it ran on (--executor "
                                f"{self.spec}): {_one_line(exc)}") from exc
        finally:
            self._client.cancel([f for f in futures if not f.done()])
        return [results[k] for k in range(len(chunks))]

    def close(self) -> None:
        self._stack.close()


def open_executor(spec: ExecutorSpec) -> Executor:
    """The executor ``spec`` names, open (a Dask one is connected, with a worker): use it
    as a context manager, which closes what it opened."""
    if spec.inline:
        return InlineExecutor(spec)
    if spec.kind == "local":
        return ProcessExecutor(spec)
    return DaskExecutor(spec)
