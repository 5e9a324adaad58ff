"""Where independent tasks run: in this process, in a local process pool, or on a Ray cluster.

``map_tasks(function, payload, items, executor)`` calls ``function(payload, index, item)``
for every item and returns the results in item order, whatever order they finish in.
``executor`` is ``None`` (serial, in this process), an ``int`` (that many local worker
processes) or ``"ray"`` (the cluster named by ``RAY_ADDRESS``, else a local one started
here). ``evaluate_policy`` runs its episodes through it, and ``baselines/train_all.py``
its training runs.

What travels: ``function`` and ``payload`` are pickled once per call with cloudpickle
(so lambdas and closures travel by value) and unpickled once per worker; each item
travels with its own task, and each result comes back. Ray is imported only when
``executor="ray"`` is asked for, so the core install never needs it.
"""

from __future__ import annotations

import argparse
import io
import multiprocessing
import os
import pickle
import sys
import tempfile
import uuid
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Literal, TypeVar

import cloudpickle

from underactuated2r import _progress
from underactuated2r._validate import choice, integer
from underactuated2r.model import THREADS_VARIABLE

__all__ = [
    "EXECUTORS",
    "Executor",
    "NotPicklableError",
    "add_executor_arguments",
    "check_executor",
    "connect_ray",
    "describe_executor",
    "dumps",
    "executor_from_options",
    "map_tasks",
]

#: The names of ``--executor``; a local process pool is ``--workers N`` with the serial executor.
EXECUTORS = ("serial", "ray")
#: ``None``: serial in this process; ``int``: local worker processes; ``"ray"``: a Ray cluster.
Executor = Literal["ray"] | int | None
#: Threads of the model's batch kernels in a worker: each worker is one CPU of the pool.
_WORKER_THREADS = "1"

T = TypeVar("T")
R = TypeVar("R")


class NotPicklableError(ValueError):
    """Something that must travel to worker processes cannot be pickled."""


def check_executor(executor: Any) -> Executor:
    """``executor`` checked: ``None``, ``"ray"`` or an integer >= 1; a ``ValueError`` naming it otherwise."""
    if executor is None or (isinstance(executor, str) and executor == "ray"):
        return executor
    if not isinstance(executor, str):
        try:
            return integer("executor", executor, low=1)
        except ValueError:
            pass
    raise ValueError(
        f"executor must be None (serial), 'ray' or an integer >= 1 (local worker processes), got {executor!r}"
    )


def executor_from_options(executor: str = "serial", workers: int | None = None) -> Executor:
    """The executor of the command line options ``--executor {serial,ray}`` and ``--workers N``.

    ``serial`` with ``workers`` >= 2 is a local pool of that many processes; ``ray`` with
    ``workers`` connects now, starting a local cluster of ``workers`` CPUs unless
    ``RAY_ADDRESS`` names one. Raises ``ValueError`` naming ``executor`` or ``workers``.
    """
    choice("executor", executor, EXECUTORS)
    if workers is not None:
        workers = integer("workers", workers, low=1)
    if executor == "ray":
        if workers is not None:
            connect_ray(num_cpus=workers)
        return "ray"
    return workers if workers is not None and workers > 1 else None


def _workers_option(text: str) -> int:
    try:
        return integer("workers", int(text), low=1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"workers must be an integer >= 1, got {text!r}") from None


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """``--executor {serial,ray}`` and ``--workers N``; turn them into an executor with ``executor_from_options``."""
    parser.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="serial",
        help="serial: this machine (with --workers N, N local processes); ray: the cluster of RAY_ADDRESS, "
        "else a local one",
    )
    parser.add_argument(
        "--workers",
        type=_workers_option,
        default=None,
        help="local worker processes; with --executor ray, the CPUs of the local cluster it starts",
    )


def connect_ray(num_cpus: int | None = None) -> Any:
    """The ``ray`` module, connected: to the running session, to ``RAY_ADDRESS``, or to a new local cluster.

    ``num_cpus`` sizes a new local cluster (all cores by default); a cluster that is
    already running keeps its own size.
    """
    try:
        import ray
    except ImportError as exc:
        raise ImportError(
            f"executor='ray' needs Ray, the distributed extra: pip install 'underactuated2r[distributed]' ({exc})"
        ) from exc
    if not ray.is_initialized():
        if os.environ.get("RAY_ADDRESS"):
            ray.init()
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False)
    return ray


def describe_executor(executor: Executor) -> dict[str, Any]:
    """What a results file records: ``{"executor": "serial" | "processes" | "ray", "workers": n, ...}``.

    For Ray, ``workers`` is the cluster's CPU count and ``address`` where it is.
    """
    executor = check_executor(executor)
    if executor is None:
        return {"executor": "serial", "workers": 1}
    if executor != "ray":
        return {"executor": "processes", "workers": int(executor)}
    ray = connect_ray()
    return {
        "executor": "ray",
        "workers": int(ray.cluster_resources().get("CPU", 0)),
        "nodes": len([node for node in ray.nodes() if node.get("Alive")]),
        "address": os.environ.get("RAY_ADDRESS") or "local",
    }


# ------------------------------------------------------------------------------ pickling


def _restore_vec_normalize(cls: type, state: dict[str, Any]) -> Any:
    obj = cls.__new__(cls)
    obj.__setstate__(state)
    return obj


class _Pickler(cloudpickle.Pickler):
    """cloudpickle, and a loaded ``VecNormalize`` as its statistics.

    SB3's ``VecNormalize.__getstate__`` deletes keys that its own ``__setstate__`` does not
    restore, so a normaliser loaded from ``vecnormalize.pkl`` cannot be pickled again; an
    agent that carries one (PPO's) could not travel without this.
    """

    def reducer_override(self, obj: Any) -> Any:
        module = sys.modules.get("stable_baselines3.common.vec_env.vec_normalize")
        if module is not None and isinstance(obj, module.VecNormalize) and getattr(obj, "venv", None) is None:
            state = {k: v for k, v in vars(obj).items() if k not in ("venv", "class_attributes", "returns")}
            return _restore_vec_normalize, (type(obj), state)
        return super().reducer_override(obj)


def dumps(obj: Any) -> bytes:
    """``obj`` pickled for worker processes; a ``NotPicklableError`` saying why when it cannot be."""
    buffer = io.BytesIO()
    try:
        _Pickler(buffer, protocol=pickle.HIGHEST_PROTOCOL).dump(obj)
    except Exception as exc:  # pickling raises TypeError, PicklingError, AttributeError, ... from any __reduce__
        raise NotPicklableError(f"{type(exc).__name__}: {exc}") from exc
    return buffer.getvalue()


# ------------------------------------------------------------------------------ workers

#: The payload a worker process unpickled last: ``(token, (function, payload))``.
_LOADED: tuple[str, Any] | None = None


def _loaded(token: str, load: Callable[[], bytes]) -> Any:
    global _LOADED
    if _LOADED is None or _LOADED[0] != token:
        os.environ[THREADS_VARIABLE] = _WORKER_THREADS
        _LOADED = (token, pickle.loads(load()))
    return _LOADED[1]


def _init_pool_worker() -> None:
    # Before anything imports torch or numpy's BLAS: one CPU per worker, no oversubscription.
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[name] = "1"


def _pool_call(path: str, token: str, index: int, item: Any) -> Any:
    function, payload = _loaded(token, Path(path).read_bytes)
    return function(payload, index, item)


def _ray_call(ref: list[Any], token: str, index: int, item: Any) -> Any:
    import ray

    # The reference comes wrapped in a list so that Ray does not fetch the payload for every task.
    function, payload = _loaded(token, lambda: ray.get(ref[0]))
    return function(payload, index, item)


_POOLS: dict[int, ProcessPoolExecutor] = {}
_RAY_REMOTE: Any = None


def _pool(workers: int) -> ProcessPoolExecutor:
    """One pool per size for the life of the process: a benchmark's many calls pay the start-up once."""
    pool = _POOLS.get(workers)
    if pool is None:
        # spawn, not fork: a forked child inherits torch's and numba's thread pools in an unusable state.
        context = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_init_pool_worker)
        _POOLS[workers] = pool
    return pool


# ------------------------------------------------------------------------------ dispatch


def map_tasks(
    function: Callable[[Any, int, T], R],
    payload: Any,
    items: Sequence[T],
    executor: Executor = None,
    *,
    progress: bool = False,
    desc: str | None = None,
    unit: str = "task",
    on_result: Callable[[int, R], None] | None = None,
) -> list[R]:
    """``[function(payload, i, item) for i, item in enumerate(items)]``, run by ``executor``.

    Results come back in item order. ``on_result(i, result)`` is called in this process
    as each one arrives (in completion order), and the progress bar advances with it.
    An exception in a task is raised here, and the tasks not yet started are cancelled.
    Raises ``NotPicklableError`` (a ``ValueError``) when ``function`` or ``payload``
    cannot be sent to worker processes.
    """
    executor = check_executor(executor)
    items = list(items)
    if executor is None:
        results: list[R] = []
        for i, item in _progress.progress(enumerate(items), enabled=progress, total=len(items), desc=desc, unit=unit):
            results.append(function(payload, i, item))
            if on_result is not None:
                on_result(i, results[-1])
        return results
    blob = dumps((function, payload))
    if not items:
        return []
    token = uuid.uuid4().hex
    with _progress.progress_bar(enabled=progress, total=len(items), desc=desc, unit=unit) as bar:

        def arrived(i: int, result: R) -> None:
            bar.update(1)
            if on_result is not None:
                on_result(i, result)

        if executor == "ray":
            return _map_ray(blob, token, items, arrived)
        return _map_pool(int(executor), blob, token, items, arrived)


def _map_pool(
    workers: int, blob: bytes, token: str, items: list[Any], arrived: Callable[[int, Any], None]
) -> list[Any]:
    results: dict[int, Any] = {}
    # The payload goes through one file that every worker reads once, not through the pipe of every task.
    with tempfile.NamedTemporaryFile(prefix="underactuated2r-", suffix=".pkl", delete=False) as handle:
        handle.write(blob)
    try:
        pool = _pool(workers)
        futures: dict[Future[Any], int] = {
            pool.submit(_pool_call, handle.name, token, i, item): i for i, item in enumerate(items)
        }
        pending = set(futures)
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    i = futures[future]
                    results[i] = future.result()
                    arrived(i, results[i])
        except BaseException:
            for future in pending:
                future.cancel()
            if _broken(pool):  # a worker died: the next call starts a fresh pool
                _POOLS.pop(workers, None)
            raise
    finally:
        Path(handle.name).unlink(missing_ok=True)
    return [results[i] for i in range(len(items))]


def _broken(pool: ProcessPoolExecutor) -> bool:
    return bool(getattr(pool, "_broken", False))


def _map_ray(blob: bytes, token: str, items: list[Any], arrived: Callable[[int, Any], None]) -> list[Any]:
    global _RAY_REMOTE
    ray = connect_ray()
    if _RAY_REMOTE is None:
        _RAY_REMOTE = ray.remote(num_cpus=1)(_ray_call)
    ref = ray.put(blob)
    refs = {_RAY_REMOTE.remote([ref], token, i, item): i for i, item in enumerate(items)}
    results: dict[int, Any] = {}
    pending = list(refs)
    try:
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            for done in finished:
                i = refs[done]
                results[i] = ray.get(done)
                arrived(i, results[i])
    except BaseException:
        for left in pending:
            ray.cancel(left)
        raise
    return [results[i] for i in range(len(items))]
