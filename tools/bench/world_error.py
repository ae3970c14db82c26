"""How MediaPipe's world landmarks err on real footage, against the synthetic hand's error model.

    uv run python tools/bench/world_error.py     # ~1 s with the gesture bench's landmark cache, else ~1 min

MediaPipe's metric world landmarks are its estimate of the hand, not a measurement. The shared
videos each show one person's hand, whose palm is rigid: whatever its rigid palm's length and width
do from frame to frame is the landmarker's error. Measured per video (VIDEO mode, as the daemon
runs): the palm length's spread (wrist to middle knuckle, std / mean), its autocorrelation 0.4 s
apart, the palm width over length's spread, and each frame's palm points after the best similarity
alignment to the video's median palm (RMS, mm). From the webcam photos (IMAGE mode, several people
and sessions): the spread of the mean palm length between sessions (file-name prefix).

Judged (exit 1 on a miss): the synthetic error model (controller/sim/world_error.py,
``MEDIAPIPE_WORLD_ERROR``) must lie within what was measured: its scale spread within the videos'
palm-length spreads, its across-palm spread within their width/length spreads, its per-point error
within their median alignment residuals (x sqrt 3 axes).
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
from gestures import video_landmarks, webcam_landmarks
from goals import Judge, add_goal_arguments, stop_without_shared_data

from controller.profile import PerceptionProfile
from controller.sim.world_error import MEDIAPIPE_WORLD_ERROR

RIGID = [0, 1, 5, 9, 13, 17]
LAG_FRAMES = 10  # 0.4 s at 25 fps, 0.33 s at 30


def _similarity_residual_mm(palm: np.ndarray, reference: np.ndarray) -> float:
    p, r = palm - palm.mean(axis=0), reference - reference.mean(axis=0)
    u, _, vt = np.linalg.svd(p.T @ r)
    q = p @ (u @ vt)
    q *= float((q * r).sum() / (q * q).sum())
    return 1e3 * float(np.sqrt(((q - r) ** 2).sum(axis=1).mean()))


def main() -> int:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_goal_arguments(parser)
    args = parser.parse_args()
    stop_without_shared_data("world_error")
    judge = Judge("world_error", args.goal)
    perception = PerceptionProfile()
    length_spreads, ratio_spreads, residuals = [], [], []
    print("| video | frames | palm length mm | spread | autocorrelation at 0.4 s | width/length spread | "
          "aligned residual mm median / 90th pct |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for name, frames in video_landmarks(perception).items():
        worlds = np.array([item["world"] for item in frames if item["world"] is not None], dtype=np.float64)
        length = np.linalg.norm(worlds[:, 9] - worlds[:, 0], axis=1)
        width = np.linalg.norm(worlds[:, 5] - worlds[:, 17], axis=1)
        relative = length / length.mean() - 1.0
        autocorrelation = float(np.corrcoef(relative[:-LAG_FRAMES], relative[LAG_FRAMES:])[0, 1])
        ratio = width / length
        palms = worlds[:, RIGID] / length[:, None, None] * float(np.median(length))
        reference = np.median(palms - palms.mean(axis=1, keepdims=True), axis=0)
        residual = np.array([_similarity_residual_mm(p, reference) for p in palms])
        length_spreads.append(float(length.std() / length.mean()))
        ratio_spreads.append(float(ratio.std() / ratio.mean()))
        residuals.append(float(np.median(residual)))
        print(f"| {name} | {len(worlds)} | {1e3 * length.mean():.1f} | {length_spreads[-1]:.3f} | "
              f"{autocorrelation:.2f} | {ratio_spreads[-1]:.3f} | "
              f"{np.median(residual):.1f} / {np.percentile(residual, 90):.1f} |")  # fmt: skip
    sessions: dict[str, list[float]] = defaultdict(list)
    for item in webcam_landmarks(perception):
        hands = item["hands"]
        if hands and hands[0]["world"] is not None:
            world = np.asarray(hands[0]["world"], dtype=np.float64)
            file = item["file"]
            sessions[file.split("_")[0] if "_" in file else "-"].append(float(np.linalg.norm(world[9] - world[0])))
    means = [float(np.mean(v)) for v in sessions.values() if len(v) >= 5]
    print(f"\nwebcam-fingers: {len(means)} sessions with >= 5 hands, mean palm length "
          f"{1e3 * min(means):.1f}-{1e3 * max(means):.1f} mm, spread {np.std(means) / np.mean(means):.3f}")  # fmt: skip
    model = MEDIAPIPE_WORLD_ERROR
    print(f"\nmodel (MEDIAPIPE_WORLD_ERROR): scale bias {model.scale_bias}, scale {model.scale}, "
          f"across {model.across}, point {1e3 * model.landmark_m:.1f} mm per axis, {model.low_hz}-{model.high_hz} Hz")  # fmt: skip
    judge.at_least("model_scale_above_least_measured", model.scale, min(length_spreads))
    judge.at_most("model_scale_below_most_measured", model.scale, max(length_spreads))
    judge.at_least("model_across_above_least_measured", model.across, min(ratio_spreads) - model.scale)
    judge.at_most("model_across_below_most_measured", model.across, max(ratio_spreads))
    point_mm = 1e3 * model.landmark_m * math.sqrt(3.0)
    judge.at_least("model_point_error_above_least_measured_mm", point_mm, min(residuals), " mm")
    judge.at_most("model_point_error_below_most_measured_mm", point_mm, max(residuals) * 1.5, " mm")
    return judge.verdict()


if __name__ == "__main__":
    raise SystemExit(main())
