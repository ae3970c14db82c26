"""Benchmark of the landmark filter on the shared videos: jitter of a still hand before/after, and lag.

    uv run python tools/bench/landmark_filter.py [--sweep]

Each video runs once through MediaPipe (VIDEO mode, default profile); the raw frames then go through
the LandmarkFilter with the profile's settings (or, with --sweep, a few alternatives).
- still: frames where the hand's centre moves less than 25 px/s (its displacement over +-4 frames);
- jitter: the RMS frame-to-frame displacement of the 21 landmarks (x, y, pixels) between two
  consecutive still frames: a still hand ideally does not move, so this is noise;
- lag: the time shift of the raw landmark tracks that best matches the filtered ones (least RMS
  difference, 2 ms steps over -20..100 ms), over every frame with a hand after the first 0.2 s.
docs/perception.md quotes the figures. Needs ../shared/data and the model (uv run handpilot setup).

Goals (judged for the profile's setting, exit 1 on a miss; tools/bench/goals.py): on every video the filter
adds at most one 30 fps frame of lag (33 ms) and never raises the jitter of a still hand.
"""

from __future__ import annotations

import argparse

import numpy as np
from goals import Judge, add_goal_arguments, stop_without_shared_data  # tools/bench/goals.py, beside this script

from controller.messages import HandFrame
from controller.perception.filter import LandmarkFilter
from controller.perception.landmarker import Landmarker
from controller.perception.quiet import native_stderr_silenced
from controller.perception.sources import VideoFileSource
from controller.profile import LandmarkFilterProfile, load_profile
from controller.shared_data import SHARED_DATA

VIDEOS = ("open_hand_moving_640x360.mp4", "raise_fist_thumbsup_1280x720.mp4", "selfie_palm_fist_wave_720x1280_hevc.mp4")
STILL_SPEED_PX_PER_S = 25.0


def _pixels(frame: HandFrame) -> np.ndarray:
    assert frame.hand is not None
    scaled: np.ndarray = np.asarray(frame.hand.image[:, :2]) * np.array([frame.width_px, frame.height_px])
    return scaled


def jitter_and_lag(raw: list[HandFrame], filtered: list[HandFrame]) -> tuple[int, float, float, int]:
    """(still frame pairs, raw jitter px, filtered jitter px, lag ms) over frames both have a hand in."""
    both = [i for i, (a, b) in enumerate(zip(raw, filtered, strict=True)) if a.hands and b.hands]
    t_s = np.array([raw[i].t_s for i in both])
    measured = np.array([_pixels(raw[i]) for i in both])
    smoothed = np.array([_pixels(filtered[i]) for i in both])
    centre = measured.mean(axis=1)
    speed = np.full(len(t_s), np.inf)
    for i in range(4, len(t_s) - 4):
        speed[i] = np.linalg.norm(centre[i + 4] - centre[i - 4]) / (t_s[i + 4] - t_s[i - 4])
    still_pairs = (speed[1:] < STILL_SPEED_PX_PER_S) & (speed[:-1] < STILL_SPEED_PX_PER_S)

    def jitter(track: np.ndarray) -> float:
        if not still_pairs.any():
            return float("nan")
        steps = np.linalg.norm(np.diff(track, axis=0), axis=2)[still_pairs]
        return float(np.sqrt((steps**2).mean()))

    settled = t_s - t_s[0] > 0.2
    best_ms, best_rms = 0, np.inf
    for lag_ms in range(-20, 101, 2):
        shifted = np.stack(
            [
                np.stack([np.interp(t_s - lag_ms / 1000.0, t_s, measured[:, j, a]) for a in range(2)], -1)
                for j in range(21)
            ],
            axis=1,
        )
        rms = float(np.sqrt(((smoothed[settled] - shifted[settled]) ** 2).sum(axis=-1).mean()))
        if rms < best_rms:
            best_ms, best_rms = lag_ms, rms
    return int(still_pairs.sum()), jitter(measured), jitter(smoothed), best_ms


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", action="store_true", help="also try other process/measurement noises")
    add_goal_arguments(parser)
    args = parser.parse_args()
    judge = Judge("landmark_filter", args.goal)
    stop_without_shared_data("landmark_filter")
    profile = load_profile()
    settings = [profile.perception.filter]
    if args.sweep:
        settings += [
            LandmarkFilterProfile(process_noise_px_per_s2=q, measurement_noise_px=r)
            for q, r in ((3000.0, 1.5), (1000.0, 2.0), (500.0, 3.0))
        ]
    with native_stderr_silenced():
        for name in VIDEOS:
            raw = []
            with (
                VideoFileSource(SHARED_DATA / "video" / name) as source,
                Landmarker(profile.perception, "video") as landmarker,
            ):
                raw = [landmarker.detect(f.image_bgr, f.t_s, f.index, name) for f in source]
            for setting in settings:
                landmark_filter = LandmarkFilter(setting)
                filtered = [landmark_filter.step(frame) for frame in raw]
                pairs, before, after, lag_ms = jitter_and_lag(raw, filtered)
                change = f"{100.0 * (after - before) / before:+.0f}%" if pairs else "n/a"
                print(
                    f"{name} (q={setting.process_noise_px_per_s2:g} px/s2, r={setting.measurement_noise_px:g} px): "
                    f"{sum(bool(f.hands) for f in raw)}/{len(raw)} frames with a hand; still pairs {pairs}: "
                    f"jitter {before:.2f} -> {after:.2f} px ({change}); lag {lag_ms} ms; "
                    f"gated {landmark_filter.stats.gated}, predicted {landmark_filter.stats.predicted}"
                )
                if setting is settings[0]:
                    short = name.split("_")[0] + "_" + name.split("_")[1]
                    judge.at_most(f"lag_ms_{short}", lag_ms, 33.0, " ms")
                    if pairs:
                        judge.at_most(f"jitter_after_over_before_{short}", after / before, 1.0)
    return judge.verdict()


if __name__ == "__main__":
    raise SystemExit(main())
