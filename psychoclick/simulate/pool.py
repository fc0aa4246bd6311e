"""The one entry point of psychoclick's parallel simulations: chunks of replications run on
an executor (:mod:`psychoclick.simulate.executors`: processes here or a Dask cluster),
results joined in the order of the chunks, so the output never depends on the executor or
the number of workers (each replication depends only on its own seed).

The local processes start from a forkserver, never by forking the caller, so a calling
script needs the ``if __name__ == "__main__":`` guard. Each worker runs compiled code on one
thread: the processes already use the cores.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from psychoclick.errors import require
from psychoclick.simulate.executors import Executor, ExecutorSpec, local, open_executor

T = TypeVar("T")


def resolve(executor: ExecutorSpec | Executor | None, workers: int | None) -> ExecutorSpec | Executor:
    """``executor`` if given, else ``local:workers`` (the older ``workers=`` argument; 1 when
    neither is given)."""
    if executor is not None:
        return executor
    w = 1 if workers is None else workers
    require(w >= 1, f"'workers' must be >= 1 (got workers={w})")
    return local(w)


def map_chunks(fn: Callable[..., T], chunks: Sequence[tuple[Any, ...]], *,
               executor: ExecutorSpec | Executor | None = None, workers: int | None = None,
               sizes: Sequence[int] | None = None,
               progress: Callable[[int], None] | None = None) -> list[T]:
    """``[fn(*args) for args in chunks]`` on ``executor``: a spec (opened for this call and
    closed after it) or an open :class:`~psychoclick.simulate.executors.Executor` (left
    open, for a caller that maps several times). ``workers=N`` without an executor means
    ``local:N``. ``progress(size)`` is called as each chunk completes (``sizes[i]``
    replications, default 1). ``fn`` and the chunks must pickle (by reference for ``fn``: a
    module-level function) unless the executor is inline."""
    executor = resolve(executor, workers)
    sizes = list(sizes) if sizes is not None else [1] * len(chunks)
    require(len(sizes) == len(chunks), f"'sizes' must have one entry per chunk "
                                       f"(got {len(sizes)} sizes, {len(chunks)} chunks)")
    if isinstance(executor, ExecutorSpec):
        if executor.kind == "local" and len(chunks) <= 1:
            # one chunk: a process pool would only add its start-up
            executor = local(1)
        with open_executor(executor) as ex:
            return ex.map(fn, chunks, sizes=sizes, progress=progress)
    return executor.map(fn, chunks, sizes=sizes, progress=progress)
