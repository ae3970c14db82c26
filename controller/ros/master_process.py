"""A roscore of our own on a free port that never outlives whoever started it (the ROS tests and the ROS bench).

roscore starts rosmaster and rosout in sessions of their own, so no process group holds them all, and a
roscore left behind keeps its port and its nodes. ``RosCore`` therefore runs roscore in a session of its
own (a Ctrl-C at the terminal reaches its owner only, which then stops it in order) and stops it on every
way out: ``stop()`` (call it from a ``finally``), ``atexit``, SIGTERM or SIGHUP to the owner (stopped, then
the signal does what it did before), and, when the owner is killed outright, the kernel's parent-death
signal (SIGTERM). ``stop()`` sends roscore SIGINT (its clean shutdown of rosmaster and rosout) and kills
whatever of its process tree is still there 15 s later. Children the owner starts beside it (ros-sim,
``handpilot run``) get the parent-death signal with ``preexec_fn=die_with_parent``.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import os
import signal
import socket
import subprocess
import time
from pathlib import Path
from types import FrameType

PR_SET_PDEATHSIG = 1  # prctl(2)
# Looked up here, not in a forked child of a threaded parent; Linux's (elsewhere the other exits still stop roscore).
_PRCTL = getattr(ctypes.CDLL(None, use_errno=True), "prctl", None)
STOP_GRACE_S = 15.0  # roscore's own shutdown of rosmaster and rosout, on a loaded machine


def die_with_parent() -> None:
    """In a child between fork and exec: the kernel sends it SIGTERM when its parent dies, even by SIGKILL."""
    if _PRCTL is not None and _PRCTL(PR_SET_PDEATHSIG, signal.SIGTERM) != 0:
        os._exit(127)  # pragma: no cover - prctl is Linux's and never fails with these arguments


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def live_parents() -> dict[int, int]:
    """The parent of every live process, by pid, from /proc (zombies, dead but not yet reaped, left out)."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue  # it ended while we looked
        if fields[0] != "Z":
            parents[int(stat.parent.name)] = int(fields[1])
    return parents


def process_tree(root: int) -> list[int]:
    """``root`` and every live process descended from it, ``root`` first (empty when ``root`` is gone)."""
    parents = live_parents()
    if root not in parents:
        return []
    tree = [root]
    for pid in tree:  # grows while it is walked: breadth first
        tree.extend(child for child, parent in parents.items() if parent == pid)
    return tree


class RosCore:
    """``roscore -p PORT`` in a session of its own; ``stop()`` ends it and its process tree, once, from any exit path."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.uri = f"http://127.0.0.1:{port}"
        self.process = subprocess.Popen(
            ["roscore", "-p", str(port)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
            preexec_fn=die_with_parent,
        )
        self._stopped = False
        atexit.register(self.stop)
        self._previous = {sig: signal.signal(sig, self._on_signal) for sig in (signal.SIGTERM, signal.SIGHUP)}

    def wait_online(self, timeout_s: float) -> bool:
        """Until the master answers (True), roscore exits or ``timeout_s`` passes (False)."""
        import rosgraph

        deadline_s = time.monotonic() + timeout_s
        while not rosgraph.is_master_online(self.uri):
            if self.process.poll() is not None or time.monotonic() > deadline_s:
                return False
            time.sleep(0.2)
        return True

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        """SIGTERM or SIGHUP to the owner: stop roscore, then let the signal do what it did before."""
        self.stop()
        previous = self._previous.get(signal.Signals(signum))
        if callable(previous):
            previous(signum, frame)
        else:
            signal.signal(signum, signal.SIG_DFL if previous is None else previous)
            os.kill(os.getpid(), signum)

    def stop(self) -> None:
        """SIGINT to roscore (its clean shutdown of rosmaster and rosout); SIGKILL to any of its tree left 15 s on."""
        if self._stopped:
            return
        self._stopped = True
        for sig, handler in self._previous.items():
            if signal.getsignal(sig) == self._on_signal:
                signal.signal(sig, handler)
        atexit.unregister(self.stop)
        tree = process_tree(self.process.pid)
        with contextlib.suppress(ProcessLookupError):
            self.process.send_signal(signal.SIGINT)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(timeout=STOP_GRACE_S)
        left = set(tree) & set(live_parents())
        for pid in left:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        if left:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(timeout=5)
