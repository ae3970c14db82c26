"""Benchmark: the 20 Hz loop's timing over minutes of replay, with live perception running beside it.

The daemon replays the scripted interaction (capture, confirm, flight, landing) again and again on the
real monotonic clock against the simulated Tello, while a LiveFeed runs MediaPipe on a 30 fps video in
its own process (restarted whenever the video ends), as a webcam would load the machine. Reports ticks,
overruns, the loop's lateness past each absolute deadline (period jitter) and the compute time per tick,
as p50/p99/max over every tick of every replay, per state (from each replay's flight log), and lists the slowest
ticks with their replay, tick index and state, so that a tail can be traced to what the loop was doing.

The loop and the frame receiver run at the priorities ``handpilot run`` gives them (SCHED_FIFO 10 and 9);
``--priority 0``, ``--receiver-priority 0``, ``--analysis-on-loop`` and ``--no-perception`` measure the
alternatives (docs/realtime.md).

``--backend mock-tello`` flies each replay through the Tello backend over UDP to a mock Tello in its own
process (``handpilot mock-tello``, restarted per replay, pinned to the perception core as a drone's own
computer would be off the laptop): the loop as it flies a real Tello, without the simulator's physics
computed on the tick. The default, ``sim``, flies the in-process simulator.

``--view`` measures the live view side by side: every other replay runs with the view served and its
page open in headless Chromium (a fresh browser per replay; without Chromium, a separate process reads
the stream), the others with no view at all. It judges the difference (docs/view.md): period jitter p99
and tick compute p99 within 0.2 ms of the replays without the view, and no overrun; exit 1 otherwise.

Before the replays, the daemon flies once from the video itself (LiveFeed at 30 fps, MediaPipe in its
worker) to measure the age of the hand frame each tick acts on, capture to command (``frame_age_p99_ms``).

Goals (judged; exit 1 when one is missed, tools/bench/goals.py): tick compute p99 <= 1.0 ms and max <= 5 ms,
period jitter p99 <= 2 ms, frame age p99 <= 70 ms at 30 fps, every replay ending with exit code 0.

Run: uv run python tools/bench/daemon_timing.py [--minutes 5] [--video PATH] [--goal NAME=LIMIT]
Needs the model (uv run handpilot setup) and ../shared/data/video for the perception load.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from goals import Judge, add_goal_arguments  # tools/bench/goals.py, beside this script

from controller.backends.base import Backend
from controller.backends.registry import open_backend
from controller.backends.sim import SimBackend
from controller.clock import MonotonicClock
from controller.flight.daemon import run_daemon
from controller.flight.ticker import TickStats
from controller.messages import HandReading
from controller.perception.camera import CameraModel
from controller.perception.live_feed import LiveFeed
from controller.perception.replay_feed import ReplayFeed
from controller.profile import Profile, load_profile
from controller.report.flightlog import read_flight_log
from controller.scheduling import keep_loop_off_the_perception_core, set_realtime_priority
from controller.shared_data import SHARED_DATA
from controller.sim.interaction import write_interaction
from controller.trajectory.hand_reader import HandReader
from controller.view.chromium import Chromium, find_chromium
from controller.view.hub import ViewHub

ROOT = Path(__file__).resolve().parents[2]
SLOWEST_SHOWN = 8  # the slowest ticks listed, with their replay, tick index and state
DEFAULT_VIDEO = SHARED_DATA / "video" / "open_hand_moving_640x360.mp4"


class ReadOnTheLoop:
    """``--analysis-on-loop``: each frame read again on the loop's thread, the first time a tick takes it.

    What the hand-reading stage would cost the tick if it ran there instead of where frames are made
    (the design call in docs/architecture.md). Everything else is the replay's.
    """

    def __init__(self, feed: ReplayFeed, reader: HandReader) -> None:
        self.feed = feed
        self.reader = reader
        self._read: dict[int, HandReading] = {}

    def latest(self, now_s: float) -> HandReading | None:
        reading = self.feed.latest(now_s)
        if reading is None:
            return None
        index = reading.frame.frame_index
        if index not in self._read:
            self._read[index] = self.reader(reading.frame, self.feed.camera)
        return self._read[index]

    def __getattr__(self, name: str) -> Any:
        return getattr(self.feed, name)


class PerceptionLoad:
    """Keeps a LiveFeed running on a video for as long as the benchmark lasts."""

    def __init__(
        self,
        video: Path,
        profile: Profile,
        worker_cpu: int | None,
        loop_priority: int,
        receiver_priority: int,
    ) -> None:
        self.video = video
        self.loop_priority = loop_priority
        self.receiver_priority = receiver_priority
        self.worker_cpu = worker_cpu
        self.profile = profile
        self.stop_event = threading.Event()
        self.frames_processed = 0
        self.frames_dropped = 0
        self.restarts = 0
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        # This bookkeeping thread belongs to the perception side: keep it off the loop's core.
        if self.worker_cpu is not None:
            os.sched_setaffinity(0, {self.worker_cpu})
        if self.loop_priority > 2:
            # A real daemon has no such thread. At normal priority on the busy perception core it would
            # be preempted while holding the GIL and stall a real-time loop (priority inversion).
            set_realtime_priority(self.loop_priority - 2)
        clock = MonotonicClock()
        while not self.stop_event.is_set():
            feed = LiveFeed(
                f"video:{self.video}",
                self.profile,
                clock,
                worker_cpu=self.worker_cpu,
                reader=HandReader(self.profile),
                receiver_priority=self.receiver_priority,
            )
            feed.start()
            while not feed.finished and not self.stop_event.is_set():
                feed.latest(clock.now_s())
                time.sleep(0.05)
            feed.stop()
            stats = feed.stats()
            self.frames_processed += int(stats.get("frames_processed", 0))
            self.frames_dropped += int(stats.get("frames_dropped", 0))
            self.restarts += 1

    def __enter__(self) -> PerceptionLoad:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_event.set()
        self.thread.join(timeout=30)


VIEW_MAX_DELTA_MS = 0.2  # jitter and compute p99 with the page open, against the replays without the view
STREAM_READER = """
import sys, urllib.request
with urllib.request.urlopen(sys.argv[1] + "events") as stream:
    while stream.read(4096):
        pass
"""


@contextlib.contextmanager
def view_open(profile: Profile) -> Iterator[ViewHub]:
    """A live view served on a free loopback port, its page open in headless Chromium (or a stream reader)."""
    hub = ViewHub(profile, "127.0.0.1", 0)
    hub.start()
    chromium = find_chromium()
    try:
        if chromium is not None:
            with Chromium(chromium) as browser:
                browser.open(hub.url)
                browser.wait_for("window.handpilot && window.handpilot.updates > 0", 30.0)
                yield hub
                drawn = browser.evaluate("window.handpilot.updates")
                render_ms = percentiles_ms([ms / 1e3 for ms in browser.evaluate("window.handpilot.renderMs")])
                print(f"  page: {drawn} updates drawn, render {render_ms} ms", flush=True)
        else:
            reader = subprocess.Popen([sys.executable, "-c", STREAM_READER, hub.url])
            try:
                yield hub
            finally:
                reader.terminate()
                reader.wait(timeout=10)
    finally:
        hub.close()
        if hub.publish_s:
            print(f"  view: {hub.published} updates published, {percentiles_ms(list(hub.publish_s))} ms each, "
                  f"{hub.ticks_dropped} ticks dropped", flush=True)  # fmt: skip


@contextlib.contextmanager
def drone(kind: str, profile: Profile, clock: MonotonicClock, port: int, cpu: int | None) -> Iterator[Backend]:
    """The replay's drone: the in-process simulator, or a mock Tello in a process of its own, over UDP."""
    if kind == "sim":
        yield SimBackend(profile.backend.sim, clock)
        return
    command = [sys.executable, "-m", "controller", "mock-tello", "--port", str(port), "--seed", "1"]
    pin = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
    mock = subprocess.Popen(command, stdout=subprocess.PIPE, text=True, preexec_fn=pin)
    try:
        assert mock.stdout is not None
        mock.stdout.readline()  # "mock-tello: listening on ..."
        yield open_backend(f"tello:127.0.0.1:{port}", profile, clock)
    finally:
        mock.terminate()
        mock.wait(timeout=10)


def percentiles_ms(values: list[float]) -> dict[str, float]:
    array = np.abs(np.array(values)) * 1e3
    return {
        "p50": round(float(np.percentile(array, 50)), 3),
        "p99": round(float(np.percentile(array, 99)), 3),
        "max": round(float(array.max()), 3),
    }


@dataclass(frozen=True)
class TickTime:
    """One tick's timing, with the state it ran in (from the replay's flight log): where the slow ticks are."""

    replay: int
    tick: int
    state: str
    compute_ms: float
    cpu_ms: float


def tick_times(replay: int, stats: TickStats, log_dir: Path) -> list[TickTime]:
    """Each timed tick of one replay beside its flight-log line (both in tick order)."""
    records = read_flight_log(log_dir)
    return [
        TickTime(replay, int(record["tick"]), str(record["state"]), compute_s * 1e3, cpu_s * 1e3)
        for record, compute_s, cpu_s in zip(records, stats.compute_s, stats.cpu_s, strict=False)
    ]


def by_state_ms(times: list[TickTime]) -> dict[str, dict[str, float]]:
    """Tick compute p50/p99/max and tick count per state: which state's ticks make the tail."""
    states = sorted({t.state for t in times})
    figures = {}
    for state in states:
        mine = [t.compute_ms / 1e3 for t in times if t.state == state]
        figures[state] = {**percentiles_ms(mine), "ticks": len(mine)}
    return figures


def frame_age_run(video: Path, profile: Profile, worker_cpu: int | None, priority: int) -> float | None:
    """The daemon flying from the video (LiveFeed, real clock): the p99 age of the frame each tick acts on, ms."""
    clock = MonotonicClock()
    feed = LiveFeed(
        f"video:{video}",
        profile,
        clock,
        worker_cpu=worker_cpu,
        reader=HandReader(profile),
        receiver_priority=max(priority - 1, 0),
    )
    summary = run_daemon(
        profile, feed, SimBackend(profile.backend.sim, clock), clock, realtime_priority=priority, max_duration_s=60.0
    )
    print(
        f"from the video: {summary.ticks} ticks, frame age p99 {summary.frame_age_p99_ms} ms, "
        f"compute p99 {summary.tick_compute_p99_ms:.3f} ms",
        flush=True,
    )
    return summary.frame_age_p99_ms


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=5.0, help="how long to replay (default 5)")
    parser.add_argument("--video", type=Path, default=DEFAULT_VIDEO, help="the video perception runs on")
    parser.add_argument("--no-perception", action="store_true", help="the loop alone, for comparison")
    parser.add_argument(
        "--backend",
        choices=("sim", "mock-tello"),
        default="sim",
        help="the drone flown: the in-process simulator (default) or a mock Tello over UDP in its own process",
    )
    parser.add_argument("--mock-port", type=int, default=9889, help="the mock Tello's command port (default 9889)")
    parser.add_argument(
        "--priority",
        type=int,
        default=load_profile(None).control.realtime_priority,
        help="the loop's SCHED_FIFO priority (0: normal priority, for comparison; default: the profile's)",
    )
    parser.add_argument(
        "--receiver-priority",
        type=int,
        default=None,
        help="SCHED_FIFO priority of the thread that takes the worker's frames (default: the loop's - 1, as "
        "handpilot run does; 0: normal, for comparison)",
    )
    parser.add_argument(
        "--view",
        action="store_true",
        help="every other replay with the live view served and its page open; judge the difference",
    )
    parser.add_argument(
        "--analysis-on-loop",
        action="store_true",
        help="read each frame (pose and PnP) again on the loop's thread, to compare with reading where frames are made",
    )
    add_goal_arguments(parser)
    args = parser.parse_args()
    judge = Judge("daemon_timing", args.goal)

    profile = load_profile(None)
    camera = CameraModel.from_profile(profile.camera)
    workdir = Path(tempfile.mkdtemp(prefix="handpilot-bench-"))
    recording = write_interaction(workdir / "recording.jsonl", camera, "figure8")

    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    worker_cpu = cores[-1] if len(cores) >= 2 else None
    keep_loop_off_the_perception_core()

    total = TickStats()
    by_view = {False: TickStats(), True: TickStats()}
    replays = 0
    states: set[str] = set()
    exit_codes: list[int] = []
    times: list[TickTime] = []
    load = (
        None
        if args.no_perception or not args.video.exists()
        else PerceptionLoad(
            args.video,
            profile,
            worker_cpu,
            args.priority,
            max(args.priority - 1, 0) if args.receiver_priority is None else args.receiver_priority,
        )
    )
    frame_age_ms = None if load is None else frame_age_run(args.video, profile, worker_cpu, args.priority)
    started = time.monotonic()
    if load is not None:
        load.__enter__()
        time.sleep(3.0)  # let the model load before the first tick is measured
    try:
        while time.monotonic() - started < args.minutes * 60.0:
            clock = MonotonicClock()
            replay = ReplayFeed(recording, start_s=None, reader=HandReader(profile))
            # --analysis-on-loop: placed when the loop starts; read again on the loop's thread
            feed = ReadOnTheLoop(replay, HandReader(profile)) if args.analysis_on_loop else replay
            viewed = args.view and replays % 2 == 0
            with (
                drone(args.backend, profile, clock, args.mock_port, worker_cpu) as backend,
                view_open(profile) if viewed else contextlib.nullcontext() as hub,
            ):
                summary = run_daemon(
                    profile,
                    feed,
                    backend,
                    clock,
                    log_dir=workdir / f"run{replays}",
                    realtime_priority=args.priority,
                    observer=hub,
                )
            for stats in (total, by_view[viewed]):
                stats.lateness_s.extend(summary.timing.lateness_s)
                stats.compute_s.extend(summary.timing.compute_s)
                stats.cpu_s.extend(summary.timing.cpu_s)
                stats.overruns += summary.overruns
            states.update(summary.states_visited)
            exit_codes.append(summary.exit_code)
            times.extend(tick_times(replays + 1, summary.timing, workdir / f"run{replays}"))
            replays += 1
            print(
                f"replay {replays}{' (view)' if viewed else ''}: {summary.ticks} ticks, overruns {summary.overruns}, "
                f"jitter p99 {summary.period_jitter_p99_ms:.3f} ms, compute p99 {summary.tick_compute_p99_ms:.3f} ms",
                flush=True,
            )
    finally:
        if load is not None:
            load.__exit__()
    result = {
        "minutes": round((time.monotonic() - started) / 60.0, 2),
        "replays": replays,
        "ticks": len(total.lateness_s),
        "overruns": total.overruns,
        "period_jitter_ms": percentiles_ms(total.lateness_s),
        "tick_compute_ms": percentiles_ms(total.compute_s),
        "tick_cpu_ms": percentiles_ms(total.cpu_s),  # the loop thread's own CPU time: wall less waiting
        "tick_compute_by_state_ms": by_state_ms(times),
        "slowest_ticks": [
            {**asdict(t), "compute_ms": round(t.compute_ms, 3), "cpu_ms": round(t.cpu_ms, 3)}
            for t in sorted(times, key=lambda t: -t.compute_ms)[:SLOWEST_SHOWN]
        ],
        "backend": args.backend,
        "exit_codes": sorted(set(exit_codes)),
        "states_visited": sorted(states),
        "perception": None
        if load is None
        else {
            "video": args.video.name,
            "frames_processed": load.frames_processed,
            "frames_dropped": load.frames_dropped,
            "video_restarts": load.restarts,
        },
    }
    result["frame_age_p99_ms"] = frame_age_ms
    if args.view:
        result["view"] = side_by_side(by_view, judge)
    print(json.dumps(result, indent=2))
    compute, jitter = result["tick_compute_ms"], result["period_jitter_ms"]
    assert isinstance(compute, dict) and isinstance(jitter, dict)
    judge.at_most("tick_compute_p99_ms", compute["p99"], 1.0, " ms")
    judge.at_most("tick_compute_max_ms", compute["max"], 5.0, " ms")
    judge.at_most("period_jitter_p99_ms", jitter["p99"], 2.0, " ms")
    if frame_age_ms is not None:
        judge.at_most("frame_age_p99_ms", frame_age_ms, 70.0, " ms")
    judge.at_most("replays_not_exit_0", sum(code != 0 for code in exit_codes), 0)
    return judge.verdict()


def side_by_side(by_view: dict[bool, TickStats], judge: Judge) -> dict[str, object]:
    """The view's replays against the others: p99s and their differences, each difference judged."""
    if not judge.at_least(
        "view_replays_each_way", min(len(by_view[True].lateness_s), len(by_view[False].lateness_s)), 1
    ):
        print(
            "--view needs at least two replays (one with the view, one without): give more --minutes", file=sys.stderr
        )
        return {}
    figures: dict[str, object] = {}
    for name, key in (("period_jitter_ms", "lateness_s"), ("tick_compute_ms", "compute_s")):
        with_view = percentiles_ms(getattr(by_view[True], key))
        without = percentiles_ms(getattr(by_view[False], key))
        delta = round(with_view["p99"] - without["p99"], 3)
        figures[name] = {"with_view": with_view, "without": without, "p99_delta": delta}
        judge.at_most(f"view_{name.removesuffix('_ms')}_p99_delta_ms", delta, VIEW_MAX_DELTA_MS, " ms")
    figures["overruns"] = {"with_view": by_view[True].overruns, "without": by_view[False].overruns}
    judge.at_most("view_overruns", by_view[True].overruns, 0)
    return figures


if __name__ == "__main__":
    raise SystemExit(main())
