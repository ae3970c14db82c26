"""The one injected monotonic clock, and a fake one that tests and replays step by hand."""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    """Seconds on a monotonic time line; ``sleep_until`` waits for an absolute deadline."""

    def now_s(self) -> float: ...

    def sleep_until(self, deadline_s: float) -> None: ...


class MonotonicClock:
    """The real clock: ``time.monotonic`` with absolute-deadline sleeps (no drift)."""

    def now_s(self) -> float:
        return time.monotonic()

    def sleep_until(self, deadline_s: float) -> None:
        # Sleep most of the way, then spin the last fraction of a millisecond for a tight deadline.
        while True:
            remaining_s = deadline_s - time.monotonic()
            if remaining_s <= 0.0:
                return
            if remaining_s > 0.002:
                time.sleep(remaining_s - 0.001)
            elif remaining_s > 0.0002:
                time.sleep(0.0)


class FakeClock:
    """A clock that only moves when told: sleeps jump straight to their deadline.

    Thread-safe, so a backend thread and the loop can share it.
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = start_s
        self._lock = threading.Lock()

    def now_s(self) -> float:
        with self._lock:
            return self._now_s

    def sleep_until(self, deadline_s: float) -> None:
        with self._lock:
            self._now_s = max(self._now_s, deadline_s)

    def advance(self, dt_s: float) -> None:
        if dt_s < 0:
            raise ValueError("a monotonic clock cannot go back")
        with self._lock:
            self._now_s += dt_s
