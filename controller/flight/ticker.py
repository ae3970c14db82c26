"""A hard-timed tick source: absolute deadlines on the injected clock, overruns counted, no drift."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from controller.clock import Clock


@dataclass(frozen=True, slots=True)
class Tick:
    """One control period: its index, its deadline, and how late it started."""

    index: int
    deadline_s: float
    started_s: float
    skipped: int  # periods skipped before this one because the previous tick overran

    @property
    def lateness_s(self) -> float:
        return self.started_s - self.deadline_s


@dataclass(slots=True)
class TickStats:
    """Timing figures of a run: lateness per tick, compute time per tick (wall clock, and the loop
    thread's own CPU time: the difference is time spent waiting, for the GIL or the core), overruns."""

    lateness_s: list[float] = field(default_factory=list)
    compute_s: list[float] = field(default_factory=list)
    cpu_s: list[float] = field(default_factory=list)
    overruns: int = 0

    def period_jitter_p99_ms(self) -> float:
        return float(np.percentile(np.abs(self.lateness_s), 99) * 1e3) if self.lateness_s else 0.0

    def tick_compute_p99_ms(self) -> float:
        return float(np.percentile(self.compute_s, 99) * 1e3) if self.compute_s else 0.0


class Ticker:
    """Yields ticks at ``rate_hz`` on absolute deadlines ``t0 + k / rate_hz``.

    A tick whose work runs past the next deadline is an overrun: it is counted, and the ticker skips
    to the next future deadline instead of bursting to catch up (a late command is worse than none).
    """

    def __init__(self, clock: Clock, rate_hz: float) -> None:
        if rate_hz <= 0:
            raise ValueError("rate_hz must be positive")
        self.clock = clock
        self.period_s = 1.0 / rate_hz
        self.stats = TickStats()
        self._start_s = clock.now_s()
        self._index = 0
        self._tick_started_s: float | None = None
        self._tick_cpu_started_s = 0.0

    def next(self) -> Tick:
        """Finish the current tick (if any), wait for the next deadline, and start it."""
        skipped = 0
        if self._tick_started_s is not None:
            finished_s = self.clock.now_s()
            self.stats.compute_s.append(finished_s - self._tick_started_s)
            self.stats.cpu_s.append(time.thread_time() - self._tick_cpu_started_s)
            next_deadline = self._start_s + (self._index + 1) * self.period_s
            if finished_s > next_deadline:
                self.stats.overruns += 1
                skipped = int((finished_s - next_deadline) // self.period_s) + 1
            self._index += 1 + skipped
        deadline_s = self._start_s + self._index * self.period_s
        self.clock.sleep_until(deadline_s)
        started_s = self.clock.now_s()
        self._tick_started_s = started_s
        self._tick_cpu_started_s = time.thread_time()
        self.stats.lateness_s.append(started_s - deadline_s)
        return Tick(index=self._index, deadline_s=deadline_s, started_s=started_s, skipped=skipped)
