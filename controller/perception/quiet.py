"""Silence MediaPipe's native log lines (LiteRT/glog write straight to file descriptor 2).

Environment switches such as GLOG_minloglevel do not reach LiteRT's logger, so the only quiet way is
to point descriptor 2 at /dev/null while Python's own ``sys.stderr`` keeps writing to the real
terminal through a duplicate. Set HANDPILOT_DEBUG=1 to see everything.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def native_stderr_silenced() -> Iterator[None]:
    """Within the block, native code's stderr goes to /dev/null; Python's ``sys.stderr`` still prints."""
    if os.environ.get("HANDPILOT_DEBUG"):
        yield
        return
    try:
        sys.stderr.flush()
        saved_fd = os.dup(2)
    except (OSError, ValueError):  # no usable descriptor 2 (embedded, closed): nothing to silence
        yield
        return
    devnull_fd = os.open(os.devnull, os.O_WRONLY)
    python_stderr = sys.stderr
    sys.stderr = os.fdopen(os.dup(saved_fd), "w", buffering=1, encoding="utf-8", errors="replace")
    os.dup2(devnull_fd, 2)
    try:
        yield
    finally:
        sys.stderr.flush()
        os.dup2(saved_fd, 2)
        sys.stderr.close()
        sys.stderr = python_stderr
        os.close(saved_fd)
        os.close(devnull_fd)
