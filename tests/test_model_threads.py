"""The batch kernels split large batches over threads: same bits, fork- and thread-safe."""

from __future__ import annotations

import multiprocessing
import threading

import numpy as np
import pytest

from underactuated2r import model
from underactuated2r.model import ArmParameters
from underactuated2r.model._parallel import _over_rows

PARAMS = ArmParameters()


def _batch(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(-3.0, 3.0, (n, 4)), rng.uniform(-5.0, 5.0, n)


def _all_kernels() -> list[np.ndarray]:
    x, tau = _batch(1500)
    coeffs = np.random.default_rng(1).normal(size=(1500, 4))
    states, torques = model.rollout_acceleration_polynomial_zoh(PARAMS, x[:, :4] * 0.1, coeffs, 0.2, 0.01, 8)
    A, B = model.step_jacobians(PARAMS, x, tau, 0.01, 8)
    return [
        model.step(PARAMS, x, tau, 0.01, 8),
        model.simulate(PARAMS, x, np.tile(tau, (3, 1)), 0.01, 8),
        model.integrate_acceleration_polynomial(PARAMS, x, coeffs, 0.5, 60, record_every=10),
        states,
        torques,
        A,
        B,
    ]


@pytest.mark.parametrize("threads", ["2", "3", "7"])
def test_split_batches_are_bit_identical_to_one_thread(monkeypatch: pytest.MonkeyPatch, threads: str) -> None:
    monkeypatch.setenv("UNDERACTUATED2R_NUM_THREADS", "1")
    serial = _all_kernels()
    monkeypatch.setenv("UNDERACTUATED2R_NUM_THREADS", threads)
    assert model.worker_threads() == int(threads)
    split = _all_kernels()
    for a, b in zip(serial, split, strict=True):
        assert np.array_equal(a, b)


def test_small_batches_stay_on_the_calling_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[int, int]] = []

    def kernel(start: int, stop: int) -> None:
        calls.append((start, stop))

    monkeypatch.setenv("UNDERACTUATED2R_NUM_THREADS", "4")
    per_arm = 32 * model.BLOCK_EVALUATION_NS  # one env step of one arm, 8 RK4 substeps
    _over_rows(kernel, 10, per_arm)  # a few microseconds: not worth a thread
    assert calls == [(0, 10)]
    calls.clear()
    _over_rows(kernel, 256, per_arm)  # the vector env at N = 256: measured faster on one thread
    assert calls == [(0, 256)]
    calls.clear()
    _over_rows(kernel, 4000, per_arm)
    assert sorted(calls) == [(0, 1000), (1000, 2000), (2000, 3000), (3000, 4000)]


@pytest.mark.parametrize("raw", ["0", "-2", "two"])
def test_thread_count_setting_is_validated(monkeypatch: pytest.MonkeyPatch, raw: str) -> None:
    monkeypatch.setenv("UNDERACTUATED2R_NUM_THREADS", raw)
    with pytest.raises(ValueError, match="UNDERACTUATED2R_NUM_THREADS"):
        model.worker_threads()


def _child_step(queue: multiprocessing.Queue) -> None:  # type: ignore[type-arg]
    x, tau = _batch(2048)
    queue.put(model.step(PARAMS, x, tau, 0.01, 8).tobytes())


def test_forked_child_can_use_batch_kernels_after_the_parent(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("UNDERACTUATED2R_NUM_THREADS", "2")
    x, tau = _batch(2048)
    expected = model.step(PARAMS, x, tau, 0.01, 8)  # the parent's pool now exists
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_child_step, args=(queue,))
    child.start()
    result = queue.get(timeout=60)  # before join: a child blocks until its queued bytes are read
    child.join(timeout=60)
    assert child.exitcode == 0
    assert result == expected.tobytes()


def test_concurrent_calls_from_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("UNDERACTUATED2R_NUM_THREADS", "2")
    x, tau = _batch(2048)
    expected = model.step(PARAMS, x, tau, 0.01, 8)
    results: list[np.ndarray] = []
    lock = threading.Lock()

    def work() -> None:
        for _ in range(20):
            out = model.step(PARAMS, x, tau, 0.01, 8)
            with lock:
                results.append(out)

    workers = [threading.Thread(target=work) for _ in range(4)]
    for w in workers:
        w.start()
    for w in workers:
        w.join(timeout=60)
    assert len(results) == 80
    assert all(np.array_equal(r, expected) for r in results)


@pytest.mark.parametrize("failing_row", [0, 900])
def test_kernel_errors_reach_the_caller_and_leave_no_stale_result(
    monkeypatch: pytest.MonkeyPatch, failing_row: int
) -> None:
    def kernel(start: int, stop: int) -> None:
        if start <= failing_row < stop:
            raise ArithmeticError(f"row {failing_row}")

    monkeypatch.setenv("UNDERACTUATED2R_NUM_THREADS", "2")
    with pytest.raises(ArithmeticError, match=f"row {failing_row}"):
        _over_rows(kernel, 1000, 32 * model.BLOCK_EVALUATION_NS)
    x, tau = _batch(2048)  # the workers are still in step after the failure
    monkeypatch.setenv("UNDERACTUATED2R_NUM_THREADS", "1")
    serial = model.step(PARAMS, x, tau, 0.01, 8)
    monkeypatch.setenv("UNDERACTUATED2R_NUM_THREADS", "2")
    assert np.array_equal(model.step(PARAMS, x, tau, 0.01, 8), serial)
