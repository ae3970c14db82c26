"""A pipe that takes no more: standard error nobody reads, as a run under a stalled pager or a service sees it."""

from __future__ import annotations

import contextlib
import os


def full_pipe() -> tuple[int, int]:
    """A pipe filled to the last byte (read end, write end): every write to it blocks until its reader reads."""
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    for chunk in (b"." * 4096, b"."):
        with contextlib.suppress(BlockingIOError):
            while True:
                os.write(write_end, chunk)
    os.set_blocking(write_end, True)
    return read_end, write_end
