"""Something done as another user (nobody) in a test: what a user without root's rights is allowed."""

from __future__ import annotations

import codecs
import os
from collections.abc import Callable

NOBODY = 65534


def as_nobody(answer: Callable[[], str]) -> str:
    """``answer()`` given by the user nobody (when root; else by this user) in a forked child, or what it raised."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        try:
            os.close(read)
            if os.geteuid() == 0:
                codecs.lookup("ascii")  # loaded now: the interpreter's own folder may be out of nobody's reach
                os.setgid(NOBODY)
                os.setuid(NOBODY)
            seen = answer()
        except BaseException as exc:  # reported to the test, whatever it is
            seen = f"{type(exc).__name__}: {exc}"
        os.write(write, seen.encode())
        os._exit(0)
    os.close(write)
    with os.fdopen(read, "rb") as pipe:
        seen = pipe.read().decode()
    os.waitpid(pid, 0)
    return seen
