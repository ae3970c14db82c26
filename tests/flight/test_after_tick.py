"""What a tick leaves for after it: queued while the tick runs, run in order on the worker once it ends."""

from __future__ import annotations

import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from controller.flight.after_tick import AfterTick, collect_garbage_due, collector_off_the_tick
from controller.scheduling import LOOP_GIL_SWITCH_INTERVAL_S, prompt_gil_handover, started


def test_that_jobs_wait_for_the_tick_to_end_and_then_run_in_the_order_queued() -> None:
    ran: list[tuple[int, str]] = []
    after = AfterTick(name="after-test")
    try:
        assert any(thread.name == "after-test" for thread in threading.enumerate())  # running before any job
        for index in range(3):
            after.post(lambda i=index: ran.append((i, threading.current_thread().name)))
        time.sleep(0.05)
        assert ran == []  # nothing runs while the tick is still going
        after.end_tick()
        after.drain(timeout_s=5.0)
        assert ran == [(0, "after-test"), (1, "after-test"), (2, "after-test")]  # on its thread, not the loop
    finally:
        after.shutdown()


def test_that_a_job_that_fails_is_raised_on_the_loop_by_the_next_end_of_tick_once() -> None:
    ran: list[str] = []

    def fail() -> None:
        raise OSError("disk full")

    after = AfterTick()
    try:
        after.post(fail)
        after.post(ran.append, "later")
        after.end_tick()
        after.drain(timeout_s=5.0)  # (waits; it raises nothing itself)
        assert ran == ["later"]  # the jobs after it still ran
        with pytest.raises(OSError, match="disk full"):
            after.end_tick()
        after.end_tick()  # raised once
    finally:
        after.shutdown()


def test_that_a_failing_start_never_hangs_the_loop_and_is_raised_by_the_first_end_of_tick() -> None:
    def refuse() -> None:
        raise OSError("no priority")

    after, ran = AfterTick(refuse), list[str]()
    try:
        after.post(ran.append, "job")
        with pytest.raises(OSError, match="no priority"):
            after.end_tick()
        after.drain(timeout_s=5.0)
        assert ran == ["job"]
    finally:
        after.shutdown()


def test_that_a_drain_that_cannot_finish_in_time_says_so_and_a_dropping_shutdown_runs_nothing_more() -> None:
    release, ran = threading.Event(), list[str]()
    after = AfterTick()
    after.post(release.wait)
    after.post(ran.append, "late")
    with pytest.raises(TimeoutError, match=r"did not finish within 0\.05 s"):
        after.drain(timeout_s=0.05)
    after.shutdown(wait=False, drop=True)  # (the loop's way out: it does not wait for a stuck job)
    release.set()
    after.shutdown(drop=True)  # joins the thread
    assert ran == []


def test_that_a_started_executor_has_its_thread_before_its_first_job() -> None:
    executor = started(ThreadPoolExecutor(1, thread_name_prefix="warm-test"))
    try:
        assert any(thread.name.startswith("warm-test") for thread in threading.enumerate())
    finally:
        executor.shutdown()


def test_that_the_gil_switch_interval_is_short_while_the_loop_runs_and_restored_after() -> None:
    before_s = sys.getswitchinterval()
    with prompt_gil_handover():
        assert sys.getswitchinterval() == pytest.approx(LOOP_GIL_SWITCH_INTERVAL_S)
    assert sys.getswitchinterval() == pytest.approx(before_s)


class _Cycle:
    """A node that refers to itself: only the cyclic collector frees it."""

    def __init__(self) -> None:
        self.me = self


def test_that_with_the_collector_off_the_tick_garbage_waits_for_collect_garbage_due() -> None:
    import gc
    import weakref

    was_enabled = gc.isenabled()
    with collector_off_the_tick():
        assert not gc.isenabled()
        gc.collect()
        cycle = weakref.ref(_Cycle())
        for _ in range(3 * gc.get_threshold()[0]):
            _Cycle()  # allocations that would have set the collector off
        assert cycle() is not None  # nothing collected it on the allocating thread
        for _ in range(gc.get_threshold()[1] + 1):  # a young collection each time its threshold is crossed
            for _ in range(gc.get_threshold()[0] + 1):
                _Cycle()
            collect_garbage_due()
        assert cycle() is None
    assert gc.isenabled() == was_enabled
