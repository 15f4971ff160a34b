"""nodes/workers.py: load shedding by design (issue 14). A stage given twice the work it can do
processes the newest input each time it is free and drops the stale ones, counted: no queue
grows. The work here is paced by the test (a semaphore per call), so nothing depends on the
machine's speed; waits are conditions with deadlines."""

from __future__ import annotations

import threading
import time

from fivesix_tracking.nodes.workers import LatestWorker, RateWindow

DEADLINE = 10.0


def _wait(cond, what: str) -> None:
    end = time.monotonic() + DEADLINE
    while not cond():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.001)


class PacedWork:
    """``fn(item)`` that records the item and returns only when the test lets one call finish."""

    def __init__(self) -> None:
        self.started: list[int] = []
        self.done: list[int] = []
        self.go = threading.Semaphore(0)

    def __call__(self, item: int) -> None:
        self.started.append(item)
        assert self.go.acquire(timeout=DEADLINE)
        self.done.append(item)


def test_twice_the_work_it_can_do_processes_the_newest_and_counts_the_rest():
    work = PacedWork()
    errors: list[Exception] = []
    w = LatestWorker(work, "paced", errors.append)
    try:
        n = 40
        for k in range(n):
            w.submit(k)
            _wait(lambda: len(work.started) > 0, "the first call")
            if k % 2 == 1:  # one call finishes every second input: the stage does half the work asked
                done = len(work.done)
                work.go.release()
                _wait(lambda: len(work.done) > done, "a call to finish")
        work.go.release()
        _wait(lambda: len(work.done) == len(work.started), "the last call")
    finally:
        w.stop()
    # every call took the newest input there was when the worker became free: never more than
    # one input behind (the one that arrived while it finished), whatever the length of the run
    assert work.started[0] == 0
    lag = [k_next - k for k, k_next in zip(work.started, work.started[1:])]
    assert all(1 <= d <= 2 for d in lag), work.started
    assert work.started[-1] == n - 1  # the newest input is always processed
    assert w.replaced == n - len(work.started)  # the stale ones are counted, none lost silently
    assert w.replaced >= n // 2 - 2 and not errors


def test_an_error_is_reported_and_the_worker_goes_on():
    seen: list[int] = []
    errors: list[Exception] = []

    def fn(item: int) -> None:
        if item == 1:
            raise ValueError("bad frame")
        seen.append(item)

    w = LatestWorker(fn, "errors", errors.append)
    try:
        for k in range(3):
            w.submit(k)
            _wait(lambda: k in seen or (k == 1 and errors), f"item {k}")
    finally:
        w.stop()
    assert [str(e) for e in errors] == ["bad frame"] and 2 in seen


def test_rate_window_over_explicit_times():
    r = RateWindow(window_s=2.0)
    r.started = 0.0
    for k in range(60):  # 30 Hz for 2 s
        r.add(k / 30.0)
    assert abs(r.rate(2.0) - 30.0) < 1.0 and r.count == 60 and r.last == 59 / 30.0
    assert r.rate(10.0) == 0.0  # silent for longer than the window
