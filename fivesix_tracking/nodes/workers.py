"""Small concurrency helpers of the nodes: the newest-item worker thread and a rate window."""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any


class RateWindow:
    """Event times over a sliding window (monotonic seconds): the rate and the last time."""

    def __init__(self, window_s: float = 5.0) -> None:
        self.window_s = float(window_s)
        self.times: deque[float] = deque()
        self.count = 0
        self.started = time.monotonic()

    def add(self, t: float | None = None) -> None:
        """Count one event at ``t`` (monotonic s; default now)."""
        t = time.monotonic() if t is None else t
        self.times.append(t)
        self.count += 1
        self._trim(t)

    def _trim(self, now: float) -> None:
        while self.times and self.times[0] < now - self.window_s:
            self.times.popleft()

    def rate(self, now: float | None = None) -> float:
        """Events per second over the window (over the time since creation when shorter)."""
        now = time.monotonic() if now is None else now
        self._trim(now)
        span = min(self.window_s, now - self.started)
        return len(self.times) / span if span > 0.5 else 0.0

    @property
    def last(self) -> float | None:
        """The time of the last event (monotonic s), ``None`` before the first."""
        return self.times[-1] if self.times else None


class LatestWorker:
    """Runs ``fn(item)`` in a daemon thread, on the newest item submitted.

    An item submitted while the previous one still waits replaces it (counted in
    :attr:`replaced`): under overload the freshest frame wins and no backlog of stale ones builds
    up. The executor stays free for the subscriptions and timers, and a long call (the first
    one loads or compiles numba kernels: seconds) does not hold up a SIGINT stop: :meth:`stop`
    waits at most ``timeout`` and the daemon thread ends with the process. An exception of
    ``fn`` goes to ``on_error`` and the worker goes on.
    """

    def __init__(self, fn: Any, name: str, on_error: Any) -> None:
        self._fn, self._on_error = fn, on_error
        self._cv = threading.Condition()
        self._item: Any = None
        self._pending = False
        self._stopping = False
        self.replaced = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, item: Any) -> None:
        """Hand ``item`` to the worker thread; an item still waiting is replaced (and counted in
        ``replaced``)."""
        with self._cv:
            if self._pending:
                self.replaced += 1
            self._item, self._pending = item, True
            self._cv.notify()

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._pending and not self._stopping:
                    self._cv.wait()
                if self._stopping:
                    return
                item, self._item, self._pending = self._item, None, False
            try:
                self._fn(item)
            except Exception as exc:  # noqa: BLE001 - reported, the worker goes on
                if not self._stopping:
                    self._on_error(exc)

    def stop(self, timeout: float = 2.0) -> None:
        """Stop taking items and wait (at most ``timeout``) for the current call to end."""
        with self._cv:
            self._stopping = True
            self._cv.notify()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout)
