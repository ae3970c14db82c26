"""Benchmark of the perception step: its cost against bare MediaPipe, and frames dropped at 30 fps.

    uv run python tools/bench/perception.py [--rounds 3] [--skip-live]

1. Cost ratio, one run, side by side: the frames of the shared videos are decoded into memory once;
   then every frame goes, in order, through both (a) bare MediaPipe: cv2.cvtColor to RGB + mp.Image +
   HandLandmarker.detect_for_video with default options, and (b) the whole perception step:
   Landmarker.detect (VIDEO mode, the default profile, conversion to HandFrame, retries as the profile
   says) + LandmarkFilter.step; which runs first alternates frame by frame, so load and caches hit
   both alike. Reported: mean and median ms per frame of each and their ratio (goal <= 1.10).
2. Drops at 30 fps: a LiveFeed (worker process pinned to one core) plays the 30 fps HEVC clip and the
   240 webcam frames as a 30 fps stream (with and without the IMAGE-mode mirror ensemble) in real time
   while this process polls it at 20 Hz like the control loop; reported: frames captured / processed /
   dropped, and how long latest() took.
docs/perception.md quotes the figures. Needs ../shared/data and the model (uv run handpilot setup).

Goals (judged, exit 1 on a miss; tools/bench/goals.py): ratio of medians <= 1.10; the 30 fps video (VIDEO
mode) drops at most 5 % of its frames; ``latest()`` never blocks the loop (max <= 1 ms on every stream).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from goals import Judge, add_goal_arguments, stop_without_shared_data  # tools/bench/goals.py, beside this script

from controller.clock import MonotonicClock
from controller.perception.filter import LandmarkFilter
from controller.perception.landmarker import Landmarker
from controller.perception.live_feed import LiveFeed
from controller.perception.model import resolve_model_path
from controller.perception.quiet import native_stderr_silenced
from controller.perception.sources import VideoFileSource
from controller.profile import Profile, load_profile
from controller.shared_data import SHARED_DATA
from controller.trajectory.hand_reader import HandReader

VIDEOS = ("open_hand_moving_640x360.mp4", "raise_fist_thumbsup_1280x720.mp4", "selfie_palm_fist_wave_720x1280_hevc.mp4")


def _decode(name: str) -> list[tuple[np.ndarray, float]]:
    with VideoFileSource(SHARED_DATA / "video" / name) as source:
        return [(frame.image_bgr, frame.t_s) for frame in source]


def _interleaved(
    frames: list[tuple[np.ndarray, float]], model: Path, profile: Profile
) -> tuple[list[float], list[float]]:
    """Both pipelines see every frame in order; per frame, which one runs first alternates."""
    import mediapipe as mp
    from mediapipe.tasks.python import vision
    from mediapipe.tasks.python.core.base_options import BaseOptions

    options = vision.HandLandmarkerOptions(
        base_options=BaseOptions(model_asset_path=str(model)), running_mode=vision.RunningMode.VIDEO
    )
    bare_costs: list[float] = []
    step_costs: list[float] = []
    landmark_filter = LandmarkFilter(profile.perception.filter)
    with (
        vision.HandLandmarker.create_from_options(options) as bare,
        Landmarker(profile.perception, mode="video") as ours,
    ):

        def run_bare(image: np.ndarray, t_s: float) -> None:
            started = time.perf_counter()
            rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
            bare.detect_for_video(mp.Image(image_format=mp.ImageFormat.SRGB, data=rgb), round(t_s * 1000))
            bare_costs.append(time.perf_counter() - started)

        def run_step(image: np.ndarray, t_s: float, index: int) -> None:
            started = time.perf_counter()
            landmark_filter.step(ours.detect(image, t_s, index, "bench"))
            step_costs.append(time.perf_counter() - started)

        for index, (image, t_s) in enumerate(frames):
            if index % 2:
                run_bare(image, t_s)
                run_step(image, t_s, index)
            else:
                run_step(image, t_s, index)
                run_bare(image, t_s)
    return bare_costs, step_costs


def cost_ratio(profile: Profile, rounds: int, judge: Judge) -> None:
    model = resolve_model_path(profile.perception.model_path)
    print("1. cost per frame, perception step vs bare MediaPipe detect_for_video (same frames, interleaved, one run)")
    all_bare: list[float] = []
    all_step: list[float] = []
    for name in VIDEOS:
        frames = _decode(name)
        bare: list[float] = []
        step: list[float] = []
        for _ in range(rounds):
            round_bare, round_step = _interleaved(frames, model, profile)
            bare += round_bare
            step += round_step
        all_bare += bare
        all_step += step
        print(
            f"   {name}: {len(frames)} frames x {rounds} rounds: bare {1000 * statistics.fmean(bare):.2f} ms, "
            f"perception {1000 * statistics.fmean(step):.2f} ms, ratio {statistics.fmean(step) / statistics.fmean(bare):.3f} "
            f"(medians {1000 * statistics.median(bare):.2f} / {1000 * statistics.median(step):.2f} ms)"
        )
    print(
        f"   all: ratio of means {statistics.fmean(all_step) / statistics.fmean(all_bare):.3f}, "
        f"ratio of medians {statistics.median(all_step) / statistics.median(all_bare):.3f} (goal <= 1.10)"
    )
    judge.at_most("cost_ratio_of_medians", statistics.median(all_step) / statistics.median(all_bare), 1.10)


def _poll_live(source: str, profile: Profile, timeout_s: float) -> dict[str, Any]:
    clock = MonotonicClock()
    feed = LiveFeed(source, profile, clock, reader=HandReader(profile))
    feed.start()
    latest_costs: list[float] = []
    next_tick_s = clock.now_s()
    deadline_s = next_tick_s + timeout_s
    while not feed.finished and clock.now_s() < deadline_s:
        started = time.perf_counter()
        feed.latest(clock.now_s())
        latest_costs.append(time.perf_counter() - started)
        next_tick_s += 0.05
        clock.sleep_until(next_tick_s)
    feed.stop()
    stats: dict[str, Any] = dict(feed.stats())
    stats["latest_p99_us"] = 1e6 * float(np.percentile(latest_costs, 99))
    stats["latest_max_us"] = 1e6 * max(latest_costs)
    stats["error"] = feed.error or ""
    return stats


def live_drops(profile: Profile, judge: Judge) -> None:
    print("2. LiveFeed in real time at 30 fps (worker process pinned to one core, polled at 20 Hz)")
    stream = profile.model_copy(update={"camera": profile.camera.model_copy(update={"fps": 30.0})})
    ensemble = stream.perception.image_mirror_ensemble
    single = stream.model_copy(
        update={"perception": stream.perception.model_copy(update={"image_mirror_ensemble": not ensemble})}
    )
    stills = str(SHARED_DATA / "images" / "webcam-fingers")
    for key, label, source, settings in (
        (
            "video",
            "HEVC 720x1280 video, 30 fps",
            str(SHARED_DATA / "video" / "selfie_palm_fist_wave_720x1280_hevc.mp4"),
            stream,
        ),
        (
            "stills",
            f"240 webcam stills as a 30 fps stream (image mode + retries, mirror ensemble {ensemble})",
            stills,
            stream,
        ),
        ("stills_other", f"the same stills, mirror ensemble {not ensemble}", stills, single),
    ):
        stats = _poll_live(source, settings, timeout_s=60.0)
        captured = int(stats.get("frames_captured", 0))
        dropped = int(stats.get("frames_dropped", 0))
        print(
            f"   {label}: captured {captured}, processed {stats.get('frames_processed', 0)}, dropped {dropped} "
            f"({100.0 * dropped / max(captured, 1):.1f}%), inference {stats.get('inference_ms_mean', 0.0):.1f} ms/frame, "
            f"startup {stats['startup_s']:.1f} s, latest() p99 {stats['latest_p99_us']:.0f} us "
            f"max {stats['latest_max_us']:.0f} us {stats['error']}"
        )
        if key == "video":
            judge.at_most("video_dropped_pct", 100.0 * dropped / max(captured, 1), 5.0, " %")
        judge.at_most(f"latest_max_ms_{key}", stats["latest_max_us"] / 1000.0, 1.0, " ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds per video for the cost ratio")
    parser.add_argument("--skip-live", action="store_true", help="only the cost ratio")
    add_goal_arguments(parser)
    args = parser.parse_args()
    judge = Judge("perception", args.goal)
    stop_without_shared_data("perception")
    profile = load_profile()
    with native_stderr_silenced():
        cost_ratio(profile, args.rounds, judge)
        if not args.skip_live:
            live_drops(profile, judge)
    return judge.verdict()


if __name__ == "__main__":
    raise SystemExit(main())
