"""The injected clocks: the fake one only moves when told, the real one honours absolute deadlines."""

from __future__ import annotations

import pytest

from controller.clock import FakeClock, MonotonicClock


def test_that_the_fake_clock_jumps_to_deadlines_and_never_goes_back() -> None:
    clock = FakeClock(10.0)
    clock.sleep_until(12.5)
    assert clock.now_s() == 12.5
    clock.sleep_until(11.0)  # a deadline in the past does not move time back
    assert clock.now_s() == 12.5
    clock.advance(0.5)
    assert clock.now_s() == 13.0
    with pytest.raises(ValueError):
        clock.advance(-1.0)


def test_that_the_monotonic_clock_wakes_at_or_after_the_deadline() -> None:
    clock = MonotonicClock()
    deadline = clock.now_s() + 0.02
    clock.sleep_until(deadline)
    assert clock.now_s() >= deadline
