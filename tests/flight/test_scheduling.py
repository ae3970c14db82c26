"""The loop's real-time priority: granted and given back, or refused with a reason; never left behind."""

from __future__ import annotations

import os

import pytest

from controller.flight.scheduling import realtime_priority

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="no POSIX scheduling here")


def test_that_priority_zero_leaves_the_thread_as_it_is() -> None:
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    with realtime_priority(0) as refused:
        assert refused == ""
        assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


def test_that_a_real_time_priority_is_granted_for_the_loop_only_or_refused_with_the_fix() -> None:
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    with realtime_priority(7) as refused:
        during = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    after = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    if refused:  # an unprivileged user: told why and how to allow it, and nothing changed
        assert "rtprio" in refused and "realtime_priority: 0" in refused
        assert during == before
    else:
        assert during == (os.SCHED_FIFO, 7)
    assert after == before
