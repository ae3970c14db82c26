"""Benchmark: how often the labelled hand is found in the 240 webcam frames, per retry setting.

    uv run python tools/bench/detection_rate.py

../shared/data/images/webcam-fingers/labels.csv gives each frame's hand box. A frame counts as found
when a detected hand's landmark centre lies in the box; a false hand is any hand whose centre lies
outside it, or any hand beyond the first. Each image is its own picture (IMAGE mode). Compared: no
retry (bare MediaPipe with default settings), each retry pass alone, both passes, all without the
mirror ensemble, and the profile's default (both passes with the mirror ensemble).
docs/perception.md quotes the figures. Needs ../shared/data and the model (uv run handpilot setup).

Goals (judged, exit 1 on a miss; tools/bench/goals.py): the profile's default finds >= 97 % of the frames
with no false hand.
"""

from __future__ import annotations

import argparse
import csv
import time

import cv2
from goals import Judge, add_goal_arguments  # tools/bench/goals.py, beside this script

from controller.perception.landmarker import Landmarker
from controller.perception.quiet import native_stderr_silenced
from controller.profile import load_profile
from controller.shared_data import SHARED_DATA, shared_data_missing

FOLDER = SHARED_DATA / "images" / "webcam-fingers"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_goal_arguments(parser)
    judge = Judge("detection_rate", parser.parse_args().goal)
    missing = shared_data_missing(FOLDER)
    if missing:
        raise SystemExit(missing)
    with (FOLDER / "labels.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    images = [cv2.imread(str(FOLDER / row["filename"])) for row in rows]
    unreadable = [row["filename"] for row, image in zip(rows, images, strict=True) if image is None]
    if unreadable:
        raise SystemExit(f"unreadable images: {' '.join(unreadable)}")
    profile = load_profile()
    default = profile.perception
    variants: list[tuple[str, tuple[str, ...], bool]] = [
        ("no retry (bare MediaPipe, default thresholds)", (), False),
        ("retry: pad", ("pad",), False),
        ("retry: flip", ("flip",), False),
        ("retry: pad, flip", ("pad", "flip"), False),
        (
            f"retry: {', '.join(default.retry_passes)}, mirror ensemble {default.image_mirror_ensemble} (profile default)",
            default.retry_passes,
            default.image_mirror_ensemble,
        ),
    ]
    with native_stderr_silenced():
        for label, passes, ensemble in variants:
            perception = default.model_copy(update={"retry_passes": passes, "image_mirror_ensemble": ensemble})
            found = false_hands = 0
            missed: list[str] = []
            started = time.perf_counter()
            with Landmarker(perception, mode="image") as landmarker:
                for index, (row, image) in enumerate(zip(rows, images, strict=True)):
                    assert image is not None
                    frame = landmarker.detect(image, 0.0, index, row["filename"])
                    box = [float(row[k]) for k in ("xmin", "ymin", "xmax", "ymax")]
                    inside = [
                        box[0] <= float(h.image[:, 0].mean()) * frame.width_px <= box[2]
                        and box[1] <= float(h.image[:, 1].mean()) * frame.height_px <= box[3]
                        for h in frame.hands
                    ]
                    found += any(inside)
                    false_hands += sum(not i for i in inside) + max(0, len(frame.hands) - 1)
                    if not any(inside):
                        missed.append(row["filename"])
            cost_ms = 1000.0 * (time.perf_counter() - started) / len(rows)
            print(
                f"{label}: found {found}/{len(rows)} = {100.0 * found / len(rows):.1f}%, false hands {false_hands}, "
                f"{cost_ms:.1f} ms/image; missed: {' '.join(missed)}"
            )
    judge.at_least("default_found_pct", 100.0 * found / len(rows), 97.0, " %")  # the last variant: the default
    judge.at_most("default_false_hands", false_hands, 0)
    return judge.verdict()


if __name__ == "__main__":
    raise SystemExit(main())
