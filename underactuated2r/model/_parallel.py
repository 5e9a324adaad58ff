"""Batch dispatch: a large batch is split over the calling thread and a pool of worker threads.

The batch kernels release the GIL and take a row range, and rows are independent, so the
results are bit-identical for any split. Plain Python threads rather than numba's
``parallel=True``, because numba's OpenMP layer kills a forked child that launches a
parallel region (multiprocessing's default on Linux) and its workqueue layer aborts on
concurrent calls from threads; this pool is safe under both.
"""

from __future__ import annotations

import os
import queue
import threading
from collections.abc import Callable

__all__ = ["BLOCK_EVALUATION_NS", "PARALLEL_MIN_NS", "SCALAR_EVALUATION_NS", "THREADS_VARIABLE", "worker_threads"]

# A split costs 10-30 us of thread hand-off (more when the worker has gone to sleep between
# env steps), so it pays only for a batch with more work than PARALLEL_MIN_NS. The work is
# estimated from the right-hand-side evaluations and their measured cost: about 4 ns in the
# block integrator's vectorised stages, about 20 ns in a scalar RK4 stage with libm sin and
# cos. On the vector env this puts 256 arms (33 us) on one thread and 1024 arms on two,
# which is what measurement says is faster.
BLOCK_EVALUATION_NS = 4
SCALAR_EVALUATION_NS = 20
PARALLEL_MIN_NS = 40_000


class _Worker:
    """One daemon thread running ``kernel(*args)`` jobs; a C ``SimpleQueue`` each way keeps the hand-off near 10 us."""

    def __init__(self) -> None:
        self.jobs: queue.SimpleQueue[tuple[Callable[..., None], tuple[object, ...]]] = queue.SimpleQueue()
        self.done: queue.SimpleQueue[BaseException | None] = queue.SimpleQueue()
        threading.Thread(target=self._run, name="underactuated2r-batch", daemon=True).start()

    def _run(self) -> None:
        while True:
            kernel, args = self.jobs.get()
            try:
                kernel(*args)
            except BaseException as exc:  # handed back to the caller, which re-raises it
                self.done.put(exc)
            else:
                self.done.put(None)


_WORKERS: list[_Worker] = []
_WORKERS_PID = 0
_WORKERS_LOCK = threading.Lock()


THREADS_VARIABLE = "UNDERACTUATED2R_NUM_THREADS"


def worker_threads() -> int:
    """Threads a large batch is split over: ``UNDERACTUATED2R_NUM_THREADS``, else the usable cores."""
    raw = os.environ.get(THREADS_VARIABLE)
    if raw is not None:
        try:
            value = int(raw)
        except ValueError:
            value = 0
        if value < 1:
            raise ValueError(f"{THREADS_VARIABLE} must be an integer >= 1, got {raw!r}")
        return value
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _over_rows(kernel: Callable[..., None], n: int, ns_per_row: int, *args: object) -> None:
    """Run ``kernel(*args, start, stop)`` over rows ``0 .. n``, split across threads when it pays.

    ``ns_per_row`` is the estimated work of one row, in ns (see ``PARALLEL_MIN_NS``).
    """
    global _WORKERS_PID
    worth = n * ns_per_row // PARALLEL_MIN_NS
    threads = min(worker_threads(), n, worth) if worth > 1 else 1  # small batches skip the look-up
    if threads <= 1 or not _WORKERS_LOCK.acquire(blocking=False):
        # One batch at a time uses the workers; a concurrent caller runs on its own thread.
        kernel(*args, 0, n)
        return
    try:
        if _WORKERS_PID != os.getpid():  # a forked child has the list but not the threads
            _WORKERS.clear()
            _WORKERS_PID = os.getpid()
        while len(_WORKERS) < threads - 1:
            _WORKERS.append(_Worker())
        bounds = [n * j // threads for j in range(threads + 1)]
        for j in range(1, threads):
            _WORKERS[j - 1].jobs.put((kernel, (*args, bounds[j], bounds[j + 1])))
        errors: list[BaseException | None] = [None]
        try:
            kernel(*args, bounds[0], bounds[1])
        except BaseException as exc:  # still collect the workers, so no stale result is left queued
            errors[0] = exc
        errors += [_WORKERS[j - 1].done.get() for j in range(1, threads)]
    finally:
        _WORKERS_LOCK.release()
    for error in errors:
        if error is not None:
            raise error
