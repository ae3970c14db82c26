"""Run ``handpilot`` with its standard error on a pseudo-terminal, as a user at a terminal sees it."""

from __future__ import annotations

import os
import pty
import select
import subprocess
import sys


def run_on_a_terminal(argv: list[str], timeout_s: float = 120.0) -> tuple[subprocess.CompletedProcess[bytes], bytes]:
    """``handpilot ARGV`` in a child process (standard output piped, standard error a terminal); what it printed
    to the terminal (a progress line is drawn only there)."""
    terminal, terminal_side = pty.openpty()
    done = subprocess.run(
        [sys.executable, "-m", "controller", *argv],
        stdout=subprocess.PIPE, stderr=terminal_side, timeout=timeout_s, check=False,
    )  # fmt: skip
    os.close(terminal_side)
    shown = b""
    while select.select([terminal], [], [], 0.5)[0]:
        try:
            chunk = os.read(terminal, 4096)
        except OSError:  # the terminal's other end is closed
            break
        if not chunk:
            break
        shown += chunk
    os.close(terminal)
    return done, shown
