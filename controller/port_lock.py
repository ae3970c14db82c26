"""One holder of the Tello's UDP ports (8889 commands, 8890 state) per machine: a file lock between processes.

djitellopy binds ("", 8889) and ("", 8890) on every address and never lets go while its process lives, and
a mock Tello standing in for a drone binds 8889 too, so two of them in one network namespace collide (the
second cannot bind, or steals the first one's state packets). Whatever binds those ports in this repository
(the Tello backend's ``connect``, the mock at port 8889, the HIL tests and the fault suite around each
flight) holds ``tello_ports`` first. It is an ``fcntl.flock`` on a file named after the network namespace
(the ports' own scope: flights in namespaces of their own never wait for each other), so it serialises
separate processes and pytest runs alike, and the kernel drops it when its holder exits, even killed: a
lock is never left stale. A waiter says who holds it; a wait that times out is an error naming the holder.

A holder's child processes (the flight a test or the suite starts) run under their parent's lock: the
holder names itself in ``HANDPILOT_TELLO_PORTS_HELD`` for them.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from controller.errors import HandpilotError, warn_on_stderr

TELLO_COMMAND_PORT = 8889  # the drone listens here; djitellopy binds it (and 8890, state) on every address
HELD_ENV = "HANDPILOT_TELLO_PORTS_HELD"  # "NAMESPACE:PID" of the ancestor that holds the lock for its children
POLL_S = 0.2


class PortsBusy(HandpilotError):
    """Another process held the Tello's UDP ports for the whole wait (exit 1: nothing flew)."""

    exit_code = 1


def network_namespace() -> str:
    """This process's network namespace (``net:[4026531840]``), the scope of its UDP ports; "host" if unknown."""
    try:
        return os.readlink("/proc/self/ns/net")
    except OSError:
        return "host"


def lock_path(namespace: str | None = None) -> Path:
    """The lock file of a network namespace's Tello ports, in the system's temporary folder."""
    digits = "".join(c for c in (namespace or network_namespace()) if c.isdigit())
    return Path(tempfile.gettempdir()) / f"handpilot-tello-udp-8889.net-{digits or 'host'}.lock"


def _ancestors() -> set[int]:
    """The pids of this process's parent, grandparent, ... (read from /proc; just the parent elsewhere)."""
    found, pid = set(), os.getppid()
    while pid > 1 and pid not in found:
        found.add(pid)
        try:
            stat = Path(f"/proc/{pid}/stat").read_text(encoding="ascii")
        except OSError:
            break
        pid = int(stat.rsplit(")", 1)[1].split()[1])
    return found


def held_by_an_ancestor() -> bool:
    """An ancestor in this network namespace holds the lock for its children (a test's or the suite's flight)."""
    namespace, _, pid = os.environ.get(HELD_ENV, "").rpartition(":")
    return namespace == network_namespace() and pid.isdigit() and int(pid) in _ancestors()


def _holder(handle: IO[str]) -> str:
    handle.seek(0)
    return handle.read().strip() or "another process"


def _command_line() -> str:
    try:
        return Path("/proc/self/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return "?"


@contextlib.contextmanager
def tello_ports(
    wait_s: float, what: str, say: Callable[[str], None] = warn_on_stderr, path: Path | None = None
) -> Iterator[None]:
    """Hold this namespace's Tello ports while the block runs; wait up to ``wait_s`` for another holder, saying
    so once, then raise ``PortsBusy`` naming it. ``what`` says who wants them (shown to the holder's waiters).
    The block's child processes run under this lock (``HANDPILOT_TELLO_PORTS_HELD``)."""
    if held_by_an_ancestor():
        yield
        return
    target = path or lock_path()
    with target.open("a+", encoding="utf-8") as handle:
        deadline_s = time.monotonic() + wait_s
        told = False
        while True:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                holder = _holder(handle)
                if time.monotonic() >= deadline_s:
                    raise PortsBusy(
                        f"the Tello's UDP ports 8889/8890 are held by {holder} (lock {target})"
                        + (f", still after {wait_s:g} s" if wait_s > 0 else ""),
                        "one Tello client (or mock at port 8889) runs per machine at a time: let that one end, "
                        "or stop it; a mock Tello on loopback takes another port (--port 9889)",
                    ) from None
                if not told:
                    say(f"{what}: waiting up to {wait_s:g} s for the Tello's UDP ports 8889/8890, held by {holder}")
                    told = True
                time.sleep(POLL_S)
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} ({what}: {_command_line()[:200]})\n")
        handle.flush()
        before = os.environ.get(HELD_ENV)
        os.environ[HELD_ENV] = f"{network_namespace()}:{os.getpid()}"
        try:
            yield
        finally:
            if before is None:
                os.environ.pop(HELD_ENV, None)
            else:
                os.environ[HELD_ENV] = before
            handle.seek(0)
            handle.truncate()
            fcntl.flock(handle, fcntl.LOCK_UN)


class ProcessPortHold:
    """The Tello ports held until this process exits (djitellopy never releases them while it lives)."""

    def __init__(self) -> None:
        self._stack: contextlib.ExitStack | None = None

    def take(self, wait_s: float, what: str) -> None:
        """Hold them from now on (once per process; PortsBusy if another holder keeps them past ``wait_s``)."""
        if self._stack is not None:
            return
        stack = contextlib.ExitStack()
        stack.enter_context(tello_ports(wait_s, what))
        self._stack = stack


FOR_THIS_PROCESS = ProcessPortHold()
