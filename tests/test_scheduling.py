"""The loop's real-time priority and awake CPUs: granted and given back, or refused with a reason; never left behind."""

from __future__ import annotations

import os
import struct
import threading
from pathlib import Path

import pytest

from controller.scheduling import cpus_awake, realtime_priority

RESET_ON_FORK = getattr(os, "SCHED_RESET_ON_FORK", 0)
pytestmark = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="no POSIX scheduling here")


def test_that_priority_zero_leaves_the_thread_as_it_is() -> None:
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    with realtime_priority(0) as refused:
        assert refused == ""
        assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


def test_that_a_real_time_priority_is_granted_for_the_loop_only_or_refused_with_the_fix() -> None:
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    helper_policy: list[int] = []
    with realtime_priority(7) as refused:
        during = (os.sched_getscheduler(0) & ~RESET_ON_FORK, os.sched_getparam(0).sched_priority)
        helper = threading.Thread(target=lambda: helper_policy.append(os.sched_getscheduler(0)))
        helper.start()
        helper.join()
    after = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    if refused:  # an unprivileged user: told why and how to allow it, and nothing changed
        assert "rtprio" in refused and "realtime_priority: 0" in refused
        assert during == (before[0] & ~RESET_ON_FORK, before[1])
    else:
        assert during == (os.SCHED_FIFO, 7)
        assert helper_policy == [os.SCHED_OTHER]  # a thread started by the loop does not inherit it
    assert after == before


def test_that_the_cpus_are_kept_awake_while_held_and_the_request_is_dropped_after(tmp_path: Path) -> None:
    device = tmp_path / "cpu_dma_latency"  # a file stands in for the kernel's device: what is written is kept
    device.write_bytes(b"")
    with cpus_awake(True, device) as refused:
        assert refused == ""
        assert struct.unpack("=i", device.read_bytes()) == (0,)  # a 0 us limit: idle CPUs poll, never halt
    with cpus_awake(False, tmp_path / "untouched") as refused:
        assert refused == ""
    assert not (tmp_path / "untouched").exists()


def test_that_a_refused_request_says_why_and_how_to_stop_asking(tmp_path: Path) -> None:
    with cpus_awake(True, tmp_path / "missing" / "cpu_dma_latency") as refused:
        assert "could not keep the CPUs awake" in refused
        assert "control.keep_cpus_awake: false" in refused
