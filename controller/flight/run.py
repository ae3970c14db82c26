"""``handpilot run``: choose the clock, open the feed and the backend, and run the daemon under signals."""

from __future__ import annotations

import sys
from datetime import UTC, datetime
from pathlib import Path

from controller.backends.registry import open_backend
from controller.clock import Clock, FakeClock, MonotonicClock
from controller.errors import UsageError
from controller.flight.daemon import InterruptCounter, RunSummary, StatusLine, run_daemon, signals_counted
from controller.flight.frame_analysis import FrameAnalyser
from controller.perception.live_feed import LiveFeed
from controller.perception.open_feed import open_feed
from controller.profile import load_profile
from controller.scheduling import keep_loop_off_the_perception_core

DEFAULT_LOG_ROOT = Path("handpilot-logs")


def choose_clock(clock_kind: str, source: str, backend_uri: str) -> Clock:
    """Simulated time only where nothing real is involved: a replay flown in the simulator."""
    simulated_ok = source.startswith("replay:") and backend_uri.split(":", 1)[0] == "sim"
    if clock_kind == "simulated" and not simulated_ok:
        raise UsageError(
            "--clock simulated needs a replay: source and the sim backend",
            "live cameras, videos and real drones run on the real clock",
        )
    if clock_kind == "simulated" or (clock_kind == "auto" and simulated_ok):
        return FakeClock()
    return MonotonicClock()


def run_command(
    *,
    profile_path: str | None,
    source: str,
    backend_uri: str | None,
    record_dir: Path | None,
    log_dir: Path | None,
    clock_kind: str = "auto",
    max_duration_s: float | None = None,
    status: str = "auto",
) -> RunSummary:
    profile = load_profile(profile_path)
    uri = backend_uri or profile.backend.uri
    clock = choose_clock(clock_kind, source, uri)
    log_dir = log_dir or DEFAULT_LOG_ROOT / datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    # Placed when the loop starts (after connecting); each frame's pose and PnP are done off the loop.
    priority = profile.control.realtime_priority if isinstance(clock, MonotonicClock) else 0
    feed = open_feed(
        source, profile, clock, start_s=None, reader=FrameAnalyser(profile), receiver_priority=max(priority - 1, 0)
    )
    if isinstance(feed, LiveFeed):
        keep_loop_off_the_perception_core()
    backend = open_backend(uri, profile, clock)
    status_line = StatusLine(sys.stderr, enabled=None if status == "auto" else status == "on")
    counter = InterruptCounter()
    with signals_counted(counter):
        return run_daemon(
            profile,
            feed,
            backend,
            clock,
            log_dir=log_dir,
            record_path=record_dir,
            interrupts=counter,
            status=status_line,
            max_duration_s=max_duration_s,
            realtime_priority=priority,
        )
