"""A child process a test starts is always reaped: signalled, heard out, and killed if it will not end.

A test that starts a process and fails an assert before it ends (or whose wait times out) left it running: an
orphan holding ports, locks and the machine's cores for the next tests. ``reaped`` ends it however the block is
left; ``signalled`` sends a stop signal and waits for what the child prints.
"""

from __future__ import annotations

import contextlib
import subprocess
from collections.abc import Iterator
from typing import AnyStr

KILLED_WAIT_S = 10.0  # a SIGKILLed child is gone at once: this only bounds a wait on a wedged kernel


def end(process: subprocess.Popen[AnyStr]) -> None:
    """Kill ``process`` if it still runs, then wait for it and close its pipes (its output is dropped)."""
    if process.poll() is None:
        process.kill()
    with contextlib.suppress(subprocess.TimeoutExpired, ValueError):  # (ValueError: its pipes already closed)
        process.communicate(timeout=KILLED_WAIT_S)


@contextlib.contextmanager
def reaped(process: subprocess.Popen[AnyStr]) -> Iterator[subprocess.Popen[AnyStr]]:
    """``process`` for the block; on leaving it (done, a failed assert, a timeout) it is ended by ``end``."""
    try:
        yield process
    finally:
        end(process)


def signalled(process: subprocess.Popen[AnyStr], signum: int, timeout_s: float = 30.0) -> tuple[AnyStr, AnyStr]:
    """Send ``signum`` (unless it has ended already) and return what it printed, (stdout, stderr), once it ends; one
    still running after ``timeout_s`` is killed, and what it printed until then is returned (its ``returncode`` is
    then -SIGKILL: the caller's assertion on it says what happened, with the output to show)."""
    if process.poll() is None:
        process.send_signal(signum)
    try:
        return process.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        return process.communicate(timeout=KILLED_WAIT_S)
