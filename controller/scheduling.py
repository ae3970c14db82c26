"""How the control loop gets the CPU: a core of its own beside perception, and a real-time priority.

On a laptop the 20 Hz loop shares the machine with MediaPipe and whatever else runs. Two things keep
its deadlines (docs/realtime.md, measured there): the perception worker pins itself to the last core
and the loop's process keeps the others; and the loop's thread asks the kernel for a fixed real-time
priority (SCHED_FIFO), so a woken tick preempts ordinary work at once instead of waiting for the
fair scheduler. The thread that receives the perception worker's frames runs just below it (it holds
the GIL the loop waits for), and while the loop runs a thread holding the GIL gives it up within
``LOOP_GIL_SWITCH_INTERVAL_S`` of the woken loop asking for it. That priority needs CAP_SYS_NICE or an rtprio limit (``ulimit -r``);
without it the loop runs at normal priority and says so. And while the loop runs, idle CPUs poll instead of
halting (``cpus_awake``): a core that halted through the loop's sleep wakes slowly and with cold caches.
``Worker`` names the off-tick thread work the tick leaves goes to, here at the bottom so that any layer may post.
``freeze_the_heap`` keeps what lives before the loop (and a replay's frames) out of the collector's walks.
"""

from __future__ import annotations

import contextlib
import gc
import os
import struct
import sys
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Protocol

# CPython makes a thread that wants the GIL wait this long before the holder must give it up (its
# default is 5 ms): a tick woken while the live view encodes its JSON or the receiver unpickles a frame
# waits at most this, not a fifth of its period. Two threads that both compute trade it this often.
LOOP_GIL_SWITCH_INTERVAL_S = 0.0005

# The kernel's PM QoS CPU latency request: held while the file is open, dropped when it is closed or the
# process ends (however it ends), so an idle state is never left forbidden behind a crashed daemon.
CPU_LATENCY_DEVICE = Path("/dev/cpu_dma_latency")


def freeze_the_heap() -> None:
    """Collect, then move everything alive out of the collector's reach (``gc.freeze``): a full collection then
    walks only what was made since, where over libraries, models and a replay's frames it would stall a tick by
    milliseconds."""
    gc.collect()
    gc.freeze()


class Worker(Protocol):
    """Where work the tick leaves runs, off the tick (the daemon's ``AfterTick`` on the real clock): ``post``
    queues a job whose result no one reads (each job guards its own failures, or the loop hears of them)."""

    def post(self, fn: Callable[..., object], /, *args: Any) -> None: ...


def keep_loop_off_the_perception_core() -> None:
    """The live feed's worker process pins itself to the last core; the loop keeps the others."""
    if not hasattr(os, "sched_getaffinity"):
        return
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) >= 2:
        os.sched_setaffinity(0, set(cores[:-1]))


def set_realtime_priority(priority: int) -> str:
    """Put the calling thread at SCHED_FIFO ``priority`` (1-99) for good; "" when granted, else why not.

    Threads and processes it starts afterwards do NOT inherit the priority (SCHED_RESET_ON_FORK): a
    helper that spins at it would starve the loop, and one that waits on a normal thread pinned to its
    core would livelock (seen with a perception worker spawned from a real-time thread).
    """
    if not hasattr(os, "sched_setscheduler"):
        return "real-time priority is not available on this system: the loop runs at normal priority"
    try:
        policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except OSError as exc:
        return (
            f"real-time priority {priority} refused ({exc.strerror or exc}): the loop runs at normal priority; "
            f"allow it with an rtprio limit (a line `USER - rtprio {priority}` in /etc/security/limits.conf) "
            "or CAP_SYS_NICE, or set control.realtime_priority: 0 to stop asking"
        )
    return ""


@contextlib.contextmanager
def realtime_priority(priority: int) -> Iterator[str]:
    """Run the calling thread at SCHED_FIFO ``priority`` (0: leave it as it is) for the duration.

    Yields what happened, for the log: "" when granted or not asked, else why not (``set_realtime_priority``).
    """
    if priority <= 0:
        yield ""
        return
    previous = (os.sched_getscheduler(0), os.sched_getparam(0)) if hasattr(os, "sched_getscheduler") else None
    refused = set_realtime_priority(priority)
    try:
        yield refused
    finally:
        if not refused and previous is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, *previous)


@contextlib.contextmanager
def cpus_awake(enabled: bool, device: Path = CPU_LATENCY_DEVICE) -> Iterator[str]:
    """For the duration, idle CPUs poll instead of halting (a CPU latency limit of 0 us); "" when held or not asked.

    A core that halts through the loop's 49 ms sleep wakes with cold caches (in a VM, after the host ran
    other work on it): the tick after it costs more than on a core that polled (docs/realtime.md). The
    cost is power: idle CPUs spin while the loop runs. Yields why not when the request cannot be made.
    """
    if not enabled:
        yield ""
        return
    try:
        handle = os.open(device, os.O_WRONLY)
    except OSError as exc:
        yield (
            f"could not keep the CPUs awake ({device}: {exc.strerror or exc}): each tick costs more after the "
            f"loop's sleep; run as root or give the user write access to {device}, or set "
            "control.keep_cpus_awake: false to stop asking"
        )
        return
    try:
        os.write(handle, struct.pack("=i", 0))
        yield ""
    finally:
        os.close(handle)


@contextlib.contextmanager
def prompt_gil_handover(interval_s: float = LOOP_GIL_SWITCH_INTERVAL_S) -> Iterator[None]:
    """For the duration, a thread holding the GIL hands it over ``interval_s`` after another asks for it."""
    previous_s = sys.getswitchinterval()
    sys.setswitchinterval(interval_s)
    try:
        yield
    finally:
        sys.setswitchinterval(previous_s)


def started(executor: ThreadPoolExecutor) -> ThreadPoolExecutor:
    """``executor`` with its thread already running: started by a job on the tick, it cost that tick ~10 ms."""
    executor.submit(int).result()
    return executor
