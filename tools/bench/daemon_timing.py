"""Benchmark: the 20 Hz loop's timing over minutes of replay, with live perception running beside it.

The daemon replays the scripted interaction (capture, confirm, flight, landing) again and again on the
real monotonic clock against the simulated Tello, while a LiveFeed runs MediaPipe on a 30 fps video in
its own process (restarted whenever the video ends), as a webcam would load the machine. Reports ticks,
overruns, the loop's lateness past each absolute deadline (period jitter) and the compute time per tick,
as p50/p99/max over every tick of every replay.

The loop and the frame receiver run at the priorities ``handpilot run`` gives them (SCHED_FIFO 10 and 9);
``--priority 0``, ``--receiver-priority 0``, ``--analysis-on-loop`` and ``--no-perception`` measure the
alternatives (docs/realtime.md).

Run: uv run python tools/bench/daemon_timing.py [--minutes 5] [--video PATH]
Needs the model (uv run handpilot setup) and ../shared/data/video for the perception load.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from controller.backends.sim import SimBackend
from controller.clock import MonotonicClock
from controller.flight.daemon import run_daemon
from controller.flight.frame_analysis import FrameAnalyser
from controller.flight.ticker import TickStats
from controller.perception.camera import CameraModel
from controller.perception.live_feed import LiveFeed
from controller.perception.recording import RecordingWriter
from controller.perception.replay_feed import ReplayFeed
from controller.profile import Profile, load_profile
from controller.scheduling import keep_loop_off_the_perception_core, set_realtime_priority
from controller.sim.synthetic_hand import shape_path, synthesize

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_VIDEO = ROOT.parent / "shared" / "data" / "video" / "open_hand_moving_640x360.mp4"


class PerceptionLoad:
    """Keeps a LiveFeed running on a video for as long as the benchmark lasts."""

    def __init__(
        self,
        video: Path,
        profile: Profile,
        worker_cpu: int | None,
        on_loop: bool,
        loop_priority: int,
        receiver_priority: int,
    ) -> None:
        self.video = video
        self.on_loop = on_loop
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
                reader=None if self.on_loop else FrameAnalyser(self.profile),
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


def percentiles_ms(values: list[float]) -> dict[str, float]:
    array = np.abs(np.array(values)) * 1e3
    return {
        "p50": round(float(np.percentile(array, 50)), 3),
        "p99": round(float(np.percentile(array, 99)), 3),
        "max": round(float(array.max()), 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=5.0, help="how long to replay (default 5)")
    parser.add_argument("--video", type=Path, default=DEFAULT_VIDEO, help="the video perception runs on")
    parser.add_argument("--no-perception", action="store_true", help="the loop alone, for comparison")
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
        "--analysis-on-loop",
        action="store_true",
        help="classify and PnP each frame on the loop's thread (as before the frame reader), for comparison",
    )
    args = parser.parse_args()

    profile = load_profile(None)
    camera = CameraModel.from_profile(profile.camera)
    t_s, path_m = shape_path("figure8")
    synth = synthesize(t_s, path_m, script="full", camera=camera, noise_px=1.0, dropout=0.02, seed=7)
    workdir = Path(tempfile.mkdtemp(prefix="handpilot-bench-"))
    recording = workdir / "recording.jsonl"
    with RecordingWriter(recording, camera, source="synthetic:figure8") as writer:
        for frame in synth.frames:
            writer.write(frame)

    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    worker_cpu = cores[-1] if len(cores) >= 2 else None
    keep_loop_off_the_perception_core()

    total = TickStats()
    replays = 0
    states: set[str] = set()
    exit_codes: list[int] = []
    load = (
        None
        if args.no_perception or not args.video.exists()
        else PerceptionLoad(
            args.video,
            profile,
            worker_cpu,
            args.analysis_on_loop,
            args.priority,
            max(args.priority - 1, 0) if args.receiver_priority is None else args.receiver_priority,
        )
    )
    started = time.monotonic()
    if load is not None:
        load.__enter__()
        time.sleep(3.0)  # let the model load before the first tick is measured
    try:
        while time.monotonic() - started < args.minutes * 60.0:
            clock = MonotonicClock()
            backend = SimBackend(profile.backend.sim, clock)
            reader = None if args.analysis_on_loop else FrameAnalyser(profile)
            feed = ReplayFeed(recording, start_s=None, clock=clock, reader=reader)  # placed when the loop starts
            summary = run_daemon(
                profile,
                feed,
                backend,
                clock,
                log_dir=workdir / f"run{replays}",
                camera=camera,
                realtime_priority=args.priority,
            )
            total.lateness_s.extend(summary.timing.lateness_s)
            total.compute_s.extend(summary.timing.compute_s)
            total.overruns += summary.overruns
            states.update(summary.states_visited)
            exit_codes.append(summary.exit_code)
            replays += 1
            print(
                f"replay {replays}: {summary.ticks} ticks, overruns {summary.overruns}, "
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
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
