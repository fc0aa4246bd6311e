"""The one worker pool of psychoclick's simulations: chunks of replications run in
processes, results joined in the order of the chunks, so the output never depends on the
number of workers (each replication depends only on its own seed).

Workers start from a forkserver that has imported psychoclick once, never by forking the
caller: once numba's OpenMP threads have run a kernel, fork() is unsafe. A calling script
therefore needs the ``if __name__ == "__main__":`` guard. Each worker runs compiled code on
one thread: the processes already use the cores.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

T = TypeVar("T")


def _init_worker() -> None:
    import numba

    numba.set_num_threads(1)


def map_chunks(fn: Callable[..., T], chunks: Sequence[tuple[Any, ...]], *, workers: int,
               sizes: Sequence[int] | None = None,
               progress: Callable[[int], None] | None = None) -> list[T]:
    """``[fn(*args) for args in chunks]``, on ``workers`` processes when workers > 1.
    ``progress(size)`` is called as each chunk completes (``sizes[i]`` replications, default 1)."""
    sizes = list(sizes) if sizes is not None else [1] * len(chunks)
    if workers <= 1 or len(chunks) <= 1:
        out = []
        for args, n in zip(chunks, sizes, strict=True):
            out.append(fn(*args))
            if progress:
                progress(n)
        return out
    ctx = multiprocessing.get_context("forkserver")
    # no effect if the server already runs; the workers then import psychoclick themselves
    ctx.set_forkserver_preload(["psychoclick.simulate.calibration"])
    results: dict[int, T] = {}
    with ProcessPoolExecutor(max_workers=min(workers, len(chunks)), mp_context=ctx,
                             initializer=_init_worker) as pool:
        futures = {pool.submit(fn, *args): k for k, args in enumerate(chunks)}
        for fut in as_completed(futures):
            k = futures[fut]
            results[k] = fut.result()
            if progress:
                progress(sizes[k])
    return [results[k] for k in range(len(chunks))]
