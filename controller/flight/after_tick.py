"""The tick's leftovers: work queued while a tick runs, handed to one worker thread in one piece as it ends.

What a tick leaves behind once its command is out (the plant identification's fit, the flight log's
line, the tracking sample, the live view's update, the garbage collection) must not cost the tick. Waking a worker in the
middle of a tick would let it contend for the GIL while the tick still has work to do, so jobs are only
queued then, and ``end_tick`` hands them over together, in order, when the tick is done: one wake-up a
tick, while the loop sleeps. ``off_tick_worker`` is the thread they run on.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from typing import Any, ParamSpec, TypeVar

from controller.scheduling import set_realtime_priority, started

P = ParamSpec("P")
T = TypeVar("T")
_Job = tuple[Future[Any] | None, Callable[..., Any], tuple[Any, ...], dict[str, Any]]  # no future: ``post``ed


class AfterTick(Executor):
    """Queues jobs during a tick; ``end_tick`` runs them, in the order queued, on ``worker``.

    ``submit`` gives each job its Future; ``post`` queues one whose result no one reads without it (a Future
    costs the tick a handful of calls: its lock and condition), and a posted job's failure is raised on the
    loop by the next ``end_tick``, as it would have been on the tick itself.
    """

    def __init__(self, worker: Executor) -> None:
        self._worker = worker
        self._queued: list[_Job] = []
        self._last: Future[None] | None = None
        self._failure: BaseException | None = None  # the first posted job's failure, not yet raised

    def submit(self, fn: Callable[P, T], /, *args: P.args, **kwargs: P.kwargs) -> Future[T]:
        future: Future[T] = Future()
        self._queued.append((future, fn, args, kwargs))
        return future

    def post(self, fn: Callable[..., object], /, *args: Any) -> None:
        """Queue ``fn(*args)``, whose result no one reads (see the class docstring)."""
        self._queued.append((None, fn, args, {}))

    def end_tick(self) -> None:
        """The tick is over: hand everything it queued to the worker (first raising a posted job's failure)."""
        if self._failure is not None:
            failure, self._failure = self._failure, None
            raise failure
        self._hand_over()

    def _hand_over(self) -> None:
        if self._queued:
            jobs, self._queued = self._queued, []
            self._last = self._worker.submit(self._run_in_order, jobs)

    def _run_in_order(self, jobs: list[_Job]) -> None:
        """On the worker: each job in turn; a failure fails its own future (a posted job's is kept for the loop)."""
        for future, fn, args, kwargs in jobs:
            if future is None:
                try:
                    fn(*args)
                except BaseException as exc:
                    self._failure = self._failure or exc
                continue
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(fn(*args, **kwargs))
            except BaseException as exc:  # the job's own future carries it to whoever asked
                future.set_exception(exc)

    def drain(self, timeout_s: float) -> None:
        """Hand over what is queued and wait until every job handed over has run."""
        self._hand_over()
        if self._last is not None:
            self._last.result(timeout=timeout_s)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._worker.shutdown(wait=wait, cancel_futures=cancel_futures)


@contextlib.contextmanager
def collector_off_the_tick() -> Iterator[None]:
    """For the duration, the cyclic garbage collector runs only when ``collect_garbage_due`` is called.

    Left to itself it runs in whichever thread's allocation crosses a threshold: on the loop's tick, a
    young collection cost that tick 0.1-0.3 ms (every sixth tick or so) and an older one up to 13 ms.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def collect_garbage_due() -> None:
    """The collection the collector's own thresholds call for now, if any (on the off-tick worker, after a tick)."""
    young, young_collections, middle_collections = gc.get_count()
    young_limit, middle_limit, old_limit = gc.get_threshold()
    if middle_collections >= old_limit:
        gc.collect(2)
    elif young_collections >= middle_limit:
        gc.collect(1)
    elif young >= young_limit:
        gc.collect(0)


def off_tick_worker(loop_priority: int) -> ThreadPoolExecutor:
    """The thread for the tick's leftovers, at SCHED_FIFO two below the loop when the loop has one.

    Its jobs (well under a millisecond a tick) start as the tick ends. At normal priority other
    processes could preempt it while it holds the GIL, and the next tick would wait for it (priority
    inversion, as with the frame receiver); just below the loop it finishes first and never delays one.
    """

    def prioritise() -> None:
        if loop_priority > 2:
            set_realtime_priority(loop_priority - 2)  # refused like the loop's own: it runs at normal priority

    return started(ThreadPoolExecutor(1, thread_name_prefix="off-tick", initializer=prioritise))
