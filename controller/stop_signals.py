"""The signals that ask a run to stop, named once for the layers that hear or ignore them alike.

The run lands on each of them (controller/flight/signals.py, docs/signals.md); the perception worker ignores them
all and leaves them to the run, which stops it after landing (controller/perception/live_feed.py).
"""

from __future__ import annotations

import signal

STOP_SIGNALS: tuple[signal.Signals, ...] = (
    signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGTSTP,
)  # fmt: skip
