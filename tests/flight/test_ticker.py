"""The hard-timed ticker: absolute deadlines, no drift, overruns counted and skipped."""

from __future__ import annotations

import pytest

from controller.clock import FakeClock
from controller.flight.ticker import Ticker


def test_that_ticks_fall_on_absolute_deadlines_without_drift() -> None:
    clock = FakeClock(100.0)
    ticker = Ticker(clock, 20.0)
    deadlines = []
    for _ in range(200):
        tick = ticker.next()
        deadlines.append(tick.deadline_s)
        clock.advance(0.013)  # work inside the period
    assert deadlines[-1] == pytest.approx(100.0 + 199 * 0.05, abs=1e-9)
    assert ticker.stats.overruns == 0
    assert ticker.stats.tick_compute_p99_ms() == pytest.approx(13.0, abs=1e-6)


def test_that_an_overrun_is_counted_and_the_missed_period_skipped() -> None:
    clock = FakeClock(0.0)
    ticker = Ticker(clock, 20.0)
    ticker.next()
    clock.advance(0.12)  # more than two periods of work
    late = ticker.next()
    assert ticker.stats.overruns == 1
    assert late.skipped == 2
    assert late.deadline_s == pytest.approx(0.15)
    clock.advance(0.01)
    assert ticker.next().deadline_s == pytest.approx(0.20)
