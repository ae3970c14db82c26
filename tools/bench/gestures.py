"""Benchmark of pose recognition on the two real data sets (docs/gesture-eval.md quotes it).

    uv run python tools/bench/gestures.py                 # the shipped recogniser (rules + prior), both data sets
    uv run python tools/bench/gestures.py --no-prior      # the rules alone, without the synthetic pose prior
    uv run python tools/bench/gestures.py --prior P.json  # another prior (tools/train_gesture_prior.py --out P.json)
    uv run python tools/bench/gestures.py --figures       # also redraw docs/figures/gesture-eval-*.png
    uv run python tools/bench/gestures.py --model M.json  # a trained model instead of the rules
    uv run python tools/bench/gestures.py --world         # finger states from MediaPipe's 3-D world landmarks
    uv run python tools/bench/gestures.py --model-fit     # + the 3-D model-hand fit for hands nobody names
    uv run python tools/bench/gestures.py --perception image_mirror_ensemble=false   # another perception setting

1. ../shared/data/landmarks/kazuhito00/keypoint.csv: 4450 rows of mirrored 2-D pixel landmarks
   (wrist-relative, scaled by the largest coordinate), labels Open / Close / Pointer. The rows are
   un-mirrored (x negated) and classified as they are; Pointer counts as right for any point_* pose.
2. ../shared/data/images/webcam-fingers: 240 webcam frames, N-hand = N raised fingers. MediaPipe's
   hand landmarker (image mode, default profile) runs once; its landmarks are cached under
   $TMPDIR/handpilot-bench (never in the repository), keyed by the perception settings and the
   landmarker's source, so a perception change is measured afresh. Scored: the extended-finger count, and
   0/1/5-hand as fist / any point_* / open_palm.
3. ../shared/data/video/*.mp4: frames in time ranges labelled by eye this session (VIDEO_LABELS;
   transitions between poses left out), MediaPipe in video mode, landmarks cached like the webcam's.
   A guard band at every stretch boundary: a labelled frame is scored only when what the hand shows
   (VIDEO_SHAPES, every frame by eye) is its label from BOUNDARY_GUARD_S before it to BOUNDARY_GUARD_S
   after it; a frame in or next to a transition (a closing hand, the thumb coming out) is not judged,
   since by eye a boundary is sure to a frame or so. The false-command check keeps no such band.
4. Synthetic in-between hands (controller.gestures.synthetic_views, one finger half bent, seed 5):
   how many are named a pose at the reader's min_confidence (they should not be); our own data.
Also timed: classify per hand (mean and p99 over the Kazuhito rows, this machine).
Neither data set was used to train anything; see docs/gesture-eval.md for what was looked at.

Goals (judged, exit 1 on a miss; tools/bench/goals.py): classify p99 < 1 ms; webcam finger count >= 0.99
and 0/1/5-hand pose >= 0.995 of the detected hands; no false command in the shared videos (issue 17).
Kazuhito00 is measured, not judged: issue 17 dropped its 0.97 criterion (docs/gesture-eval.md).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import TypedDict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))  # gesture_figures.py, one folder up

from gesture_figures import draw_skeleton  # noqa: E402
from goals import Judge, add_goal_arguments, stop_without_shared_data  # noqa: E402  tools/bench/goals.py, beside this script

from controller.gestures.evaluate import Evaluation, evaluate, report_text, save_confusion_png  # noqa: E402
from controller.gestures.geometry import INDEX, OUTWARD_MID, straightness  # noqa: E402
from controller.gestures.model import TrainedRecognizer, load_model  # noqa: E402
from controller.gestures.poses import DEFAULT_RECOGNIZER, PoseRecognizer, RuleRecognizer  # noqa: E402
from controller.gestures.prior import PRIOR_PATH  # noqa: E402
from controller.messages import FloatArray, HandObservation, frozen_array  # noqa: E402
from controller.profile import PerceptionProfile  # noqa: E402
from controller.report.plots import save_figure  # noqa: E402
from controller.shared_data import SHARED_DATA  # noqa: E402

KAZUHITO = SHARED_DATA / "landmarks" / "kazuhito00" / "keypoint.csv"
WEBCAM = SHARED_DATA / "images" / "webcam-fingers"
FIGURES = REPO / "docs" / "figures"
KAZUHITO_CLASSES = {0: "open", 1: "close", 2: "pointer"}
TURNED_BACK_STRAIGHTNESS = 0.85  # an index this straight is no curled finger (a curled one keeps ~0.45)
VIDEOS = SHARED_DATA / "video"
# (first frame, last frame, pose) per video, labelled by eye from contact sheets; frames between
# the ranges are transitions (half-closed hands, the hand entering) and are not scored.
VIDEO_LABELS: dict[str, tuple[tuple[int, int, str], ...]] = {
    "open_hand_moving_640x360.mp4": ((36, 201, "open_palm"),),
    "raise_fist_thumbsup_1280x720.mp4": ((32, 44, "fist"), (56, 194, "thumbs_up")),
    "selfie_palm_fist_wave_720x1280_hevc.mp4": (
        (0, 24, "open_palm"), (28, 34, "fist"), (54, 120, "open_palm"), (130, 134, "fist"), (156, 177, "thumbs_up"),
    ),
}  # fmt: skip


# What the hand shows in every frame, by eye from contact sheets of every frame around each change
# (issue 17), for the false-command check: "transition" = the hand between gestures (closing,
# opening, the thumb coming out). The scored ranges above stay as they were.
VIDEO_SHAPES: dict[str, tuple[tuple[int, int, str], ...]] = {
    "open_hand_moving_640x360.mp4": ((0, 201, "open_palm"),),  # open throughout, moving into view
    "raise_fist_thumbsup_1280x720.mp4": ((24, 50, "fist"), (51, 55, "transition"), (56, 194, "thumbs_up")),
    "selfie_palm_fist_wave_720x1280_hevc.mp4": (
        (0, 27, "open_palm"), (28, 28, "transition"), (29, 36, "fist"), (37, 41, "open_palm"), (42, 48, "fist"),
        (49, 125, "open_palm"), (126, 126, "transition"), (127, 136, "fist"), (137, 143, "open_palm"),
        (144, 153, "transition"), (154, 177, "thumbs_up"), (178, 179, "transition"),
    ),
}  # fmt: skip


BOUNDARY_GUARD_S = 0.05  # scored frames keep this far from any change of what the hand shows (1-2 frames)
Landmarks = list[list[float]]  # 21 landmarks as JSON keeps them: (x, y, z) each


class HandJSON(TypedDict):
    """One hand of a landmark cache: MediaPipe's handedness, its image landmarks (normalised), its world ones (m)."""

    handedness: str
    image: Landmarks
    world: Landmarks | None


class WebcamFrame(TypedDict):
    """One labelled webcam-fingers image of ``webcam_landmarks``: its file, the fingers shown, size (px), hands."""

    file: str
    fingers: int
    w: int
    h: int
    hands: list[HandJSON]


class VideoFrame(TypedDict):
    """One frame of ``video_landmarks``: index, time (s), size (px), the one hand's landmarks (None: no hand)."""

    frame: int
    t_s: float
    w: int
    h: int
    image: Landmarks | None
    world: Landmarks | None


def hand_json(hand: HandObservation) -> HandJSON:
    """A hand as the landmark caches keep it."""
    world = None if hand.world_m is None else hand.world_m.tolist()
    return {"handedness": hand.handedness, "image": hand.image.tolist(), "world": world}


def cached_hand(hand: HandJSON) -> HandObservation:
    """A cached hand as the recogniser takes it."""
    world = hand["world"]
    return HandObservation(
        hand["handedness"], 1.0, frozen_array(hand["image"]), None if world is None else frozen_array(world)
    )


def video_fps(frames: list[VideoFrame]) -> float:
    """The frame rate of a cached video (frames per second, from its first and last time stamps)."""
    return (len(frames) - 1) / max(frames[-1]["t_s"] - frames[0]["t_s"], 1e-9)


def shown(name: str, index: int) -> str:
    """What the hand shows in frame ``index`` of video ``name`` (VIDEO_SHAPES), "no hand" outside its stretches."""
    return next((p for a, b, p in VIDEO_SHAPES[name] if a <= index <= b), "no hand")


def steadily_shown(name: str, index: int, guard_frames: int) -> str | None:
    """What the hand shows from ``guard_frames`` before frame ``index`` to as many after; None if that changes."""
    seen = {shown(name, i) for i in range(index - guard_frames, index + guard_frames + 1)}
    return seen.pop() if len(seen) == 1 else None


def kazuhito_group(pose: str) -> str:
    """A pose in the data set's own classes (anything else keeps its pose name)."""
    if pose.startswith("point_"):
        return "pointer"
    return {"open_palm": "open", "fist": "close"}.get(pose, pose)


def bench_kazuhito(recognizer: PoseRecognizer, judge: Judge) -> Evaluation:
    data = np.loadtxt(KAZUHITO, delimiter=",")
    truth, predicted, items = [], [], []
    direction: Counter[str] = Counter()
    durations_s = []
    turned_back: Counter[str] = Counter()
    for row_number, row in enumerate(data, start=1):
        points = kazuhito_points(row)
        if index_turned_back(points):
            turned_back[KAZUHITO_CLASSES[int(row[0])]] += 1
        hand = flat_hand(points)
        start_s = time.perf_counter()
        pose = recognizer.classify(hand, 1, 1).pose.value
        durations_s.append(time.perf_counter() - start_s)
        if int(row[0]) == 2 and pose.startswith("point_"):
            direction[pose] += 1
        truth.append(KAZUHITO_CLASSES[int(row[0])])
        predicted.append(kazuhito_group(pose))
        items.append(f"row {row_number}")
    result = evaluate(truth, predicted, items)
    print(report_text(result, f"Kazuhito00 keypoint.csv, {recognizer.name}", max_mistakes=0))
    print(f"pointer rows by direction: {dict(direction.most_common())}")
    print(f"rows with a straight index turned back over the palm: {dict(turned_back.most_common())}")
    mean_ms, p99_ms = 1e3 * float(np.mean(durations_s)), 1e3 * float(np.percentile(durations_s, 99))
    print(f"classify per hand: mean {mean_ms:.3f} ms, p99 {p99_ms:.3f} ms (budget < 1 ms)")
    judge.at_most("classify_p99_ms", p99_ms, 1.0, " ms")
    for name in ("open", "close", "pointer"):
        # no goal: issue 17 dropped the 0.97 criterion (more than the data allows, docs/gesture-eval.md)
        print(f"  {name}: {result.recall_of(name):.3f} of rows read as the right pose")
    return result


def kazuhito_points(row: FloatArray) -> FloatArray:
    """One keypoint.csv row's 21 landmarks, un-mirrored (the data set's frames were mirrored)."""
    points = row[1:].reshape(21, 2).copy()
    points[:, 0] = -points[:, 0]
    return points


def flat_hand(points: FloatArray) -> HandObservation:
    """21 2-D points (a keypoint.csv row's, a synthetic view's) as a hand the recogniser reads with a 1x1 image."""
    return HandObservation("", 1.0, frozen_array(np.column_stack((points, np.zeros(len(points))))))


def index_turned_back(points: FloatArray) -> bool:
    """A straight index turned back over the palm past the outward veto: the shape of the big failures."""
    index_direction = points[INDEX[3]] - points[INDEX[0]]
    palm_direction = points[INDEX[0]] - points[0]
    cosine = float(index_direction @ palm_direction) / float(
        np.linalg.norm(index_direction) * np.linalg.norm(palm_direction)
    )
    return straightness(points, INDEX) > TURNED_BACK_STRAIGHTNESS and cosine < OUTWARD_MID


def save_turned_back_png(path: Path, per_class: int = 6) -> None:
    """Close and Pointer rows of keypoint.csv whose index is straight and turned back, side by side.

    The rows are evenly spaced through each class's turned-back rows (no choosing by eye); each is
    drawn as the recogniser reads it (extended fingers thick).
    """
    data = np.loadtxt(KAZUHITO, delimiter=",")
    fig, axes = plt.subplots(2, per_class, figsize=(1.7 * per_class, 4.0))
    for axes_row, label in zip(axes, (1, 2), strict=True):
        rows = [i for i, row in enumerate(data) if int(row[0]) == label and index_turned_back(kazuhito_points(row))]
        for ax, i in zip(axes_row, np.array(rows)[np.linspace(0, len(rows) - 1, per_class).astype(int)], strict=True):
            points = kazuhito_points(data[i])
            hand = flat_hand(points)
            estimate = DEFAULT_RECOGNIZER.classify(hand, 1, 1)
            draw_skeleton(ax, points, estimate.fingers)
            ax.set_title(f"{KAZUHITO_CLASSES[label]} row {i + 1}\nread: {estimate.pose.value}", fontsize=8)
    fig.suptitle("Kazuhito00: a straight index turned back over the palm (top: Close, bottom: Pointer)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=80)


def landmark_cache(name: str, perception: PerceptionProfile) -> Path:
    """Where landmarks of ``name`` are cached: one file per perception setting and landmarker source."""
    digest = hashlib.sha256(perception.model_dump_json().encode())
    digest.update((REPO / "controller" / "perception" / "landmarker.py").read_bytes())
    folder = Path(os.environ.get("TMPDIR", tempfile.gettempdir())) / "handpilot-bench"
    return folder / f"{name}-{digest.hexdigest()[:12]}.json"


def webcam_landmarks(perception: PerceptionProfile) -> list[WebcamFrame]:
    """MediaPipe's landmarks for every labelled frame, from the cache when it is there."""
    cache = landmark_cache("webcam-fingers", perception)
    if cache.is_file():
        cached: list[WebcamFrame] = json.loads(cache.read_text())
        return cached
    import cv2

    from controller.perception.landmarker import Landmarker
    from controller.perception.quiet import native_stderr_silenced

    with (WEBCAM / "labels.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    out: list[WebcamFrame] = []
    with native_stderr_silenced(), Landmarker(perception, mode="image") as landmarker:
        for index, row in enumerate(rows):
            image = cv2.imread(str(WEBCAM / row["filename"]))
            if image is None:
                raise SystemExit(f"{WEBCAM / row['filename']}: not a readable image")
            frame = landmarker.detect(image, 0.0, index, row["filename"])
            out.append({"file": row["filename"], "fingers": int(row["class"][0]), "w": frame.width_px,
                        "h": frame.height_px, "hands": [hand_json(h) for h in frame.hands]})  # fmt: skip
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(out))
    return out


def bench_webcam(
    recognizer: PoseRecognizer, perception: PerceptionProfile, judge: Judge
) -> tuple[Evaluation, Evaluation]:
    frames = webcam_landmarks(perception)
    truth, counted, items = [], [], []
    pose_truth, pose_predicted, pose_items = [], [], []
    poses_by_class: dict[int, Counter[str]] = {n: Counter() for n in range(6)}
    missed = 0
    for item in frames:
        hands = item["hands"]
        if not hands:
            missed += 1
            continue
        estimate = recognizer.classify(cached_hand(hands[0]), item["w"], item["h"])
        n = item["fingers"]
        truth.append(f"{n} fingers")
        counted.append(f"{estimate.fingers.count()} fingers")
        items.append(item["file"])
        poses_by_class[n][estimate.pose.value] += 1
        if n in (0, 1, 5):
            pose_truth.append({0: "fist", 1: "point_*", 5: "open_palm"}[n])
            pose_predicted.append("point_*" if estimate.pose.value.startswith("point_") else estimate.pose.value)
            pose_items.append(item["file"])
    counts = evaluate(truth, counted, items)
    poses = evaluate(pose_truth, pose_predicted, pose_items)
    print(f"webcam-fingers: {len(frames)} frames, hand detected in {len(frames) - missed}")
    print(report_text(counts, f"extended-finger count, {recognizer.name}", max_mistakes=30))
    print(f"  finger count right for {counts.accuracy:.3f} of detected hands (target >= 0.99)")
    judge.at_least("webcam_finger_count_accuracy", counts.accuracy, 0.99)  # issue 17
    print(report_text(poses, f"0/1/5-hand as fist / point_* / open_palm, {recognizer.name}", max_mistakes=30))
    print(f"  right pose for {poses.accuracy:.3f} of detected 0/1/5-hand frames (target >= 0.995)")
    judge.at_least("webcam_015_pose_accuracy", poses.accuracy, 0.995)  # issue 17
    print("poses read per class:")
    for n, found in poses_by_class.items():
        print(f"  {n}-hand: {dict(found.most_common())}")
    return counts, poses


def video_landmarks(perception: PerceptionProfile) -> dict[str, list[VideoFrame]]:
    """MediaPipe's landmarks (video mode) for every frame of the labelled videos, cached."""
    cache = landmark_cache("videos-world", perception)
    if cache.is_file():
        cached: dict[str, list[VideoFrame]] = json.loads(cache.read_text())
        return cached
    from controller.perception.offline import landmark_frames
    from controller.perception.quiet import native_stderr_silenced
    from controller.profile import Profile

    out: dict[str, list[VideoFrame]] = {}
    with native_stderr_silenced():
        for name in VIDEO_LABELS:
            out[name] = [
                {"frame": f.frame_index, "t_s": f.t_s, "w": f.width_px, "h": f.height_px,
                 "image": None if f.hand is None else f.hand.image.tolist(),
                 "world": None if f.hand is None or f.hand.world_m is None else f.hand.world_m.tolist()}
                for f in landmark_frames([str(VIDEOS / name)], Profile(perception=perception))
            ]  # fmt: skip
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(out))
    return out


def bench_videos(recognizer: PoseRecognizer, perception: PerceptionProfile) -> Evaluation:
    """Poses read in the labelled frame ranges of the shared videos (a frame without a hand: no_hand), each
    frame judged only outside the guard band of a stretch boundary (BOUNDARY_GUARD_S)."""
    truth, predicted, items = [], [], []
    guarded = 0
    for name, frames in video_landmarks(perception).items():
        guard_frames = round(BOUNDARY_GUARD_S * video_fps(frames))
        for item in frames:
            index = item["frame"]
            label = next((pose for first, last, pose in VIDEO_LABELS[name] if first <= index <= last), None)
            if label is None:
                continue
            if steadily_shown(name, index, guard_frames) != label:
                guarded += 1
                continue
            hand = video_hand(item)
            guess = "no_hand" if hand is None else recognizer.classify(hand, item["w"], item["h"]).pose.value
            truth.append(label)
            predicted.append(guess)
            items.append(f"{name}#{index}")
    result = evaluate(truth, predicted, items)
    print(report_text(result, f"shared videos, frames labelled by eye, {recognizer.name}", max_mistakes=20))
    print(f"({guarded} labelled frames within {BOUNDARY_GUARD_S:g} s of a stretch boundary not judged)")
    return result


def video_hand(item: VideoFrame) -> HandObservation | None:
    """The hand of one cached video frame, with its world landmarks (as the daemon sees it)."""
    image, world = item["image"], item["world"]
    if image is None:
        return None
    return HandObservation("", 1.0, frozen_array(image), None if world is None else frozen_array(world))


def bench_video_commands(recognizer: PoseRecognizer, perception: PerceptionProfile) -> int:
    """Commands the profile's GestureReader starts in the shared videos, played at their own frame rate.

    A command is right when the hand shows its pose (``VIDEO_SHAPES``) where its hold began (``hold_s``
    before) and where it fired; any other command is false: fired from a hand between gestures or
    against what the hand shows. Returns the number of false commands.
    """
    from controller.gestures.reader import GestureReader
    from controller.messages import HandFrame
    from controller.perception.camera import CameraModel
    from controller.profile import Profile
    from controller.trajectory.hand_reader import HandReader

    profile = Profile()
    gestures = profile.gestures
    hand_reader = HandReader(profile, recognizer)
    false = 0
    for name, frames in video_landmarks(perception).items():
        reader = GestureReader(gestures)
        fired = []
        for item in frames:
            hand = video_hand(item)
            frame = HandFrame(item["t_s"], item["frame"], item["w"], item["h"], () if hand is None else (hand,), name)
            camera = CameraModel.from_profile(profile.camera, frame.width_px, frame.height_px)
            reading = reader.update(frame.t_s, hand_reader(frame, camera))
            if reading.command_started and reading.command is not None:
                fired.append((frame.frame_index, frame.t_s, reading.held_pose.value, reading.command.value))
        fps = video_fps(frames)
        for index, _, pose, command in fired:
            began = index - round(gestures.hold_s * fps)
            showing = [shown(name, i) for i in (began, index)]
            right = showing == [pose, pose]
            false += not right
            print(f"  {name} frame {index}: {command} ({pose}; the hand shows {showing[0]} at the hold's start, "
                  f"{showing[1]} now) {'right' if right else 'FALSE'}")  # fmt: skip
        if not fired:
            print(f"  {name}: no command")
    print(f"shared videos: {false} false command(s) (goal 0)")
    return false


def bench_in_between(recognizer: PoseRecognizer, count: int = 400) -> float:
    """The share of synthetic half-bent hands named a pose at confidence >= 0.6 (lower is safer)."""
    from controller.gestures.synthetic_views import in_between_views

    named = 0
    for points in in_between_views(count, seed=5):
        hand = flat_hand(points)
        estimate = recognizer.classify(hand, 1, 1)
        named += estimate.pose.value != "none" and estimate.confidence >= 0.6
    share = named / count
    print(f"synthetic in-between hands (one finger half bent) named a pose: {share:.3f} of {count}")
    return share


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", type=Path, default=None, help="a trained gesture model instead of the rules")
    parser.add_argument("--world", action="store_true", help="rules read fingers from the 3-D world landmarks")
    parser.add_argument("--no-prior", action="store_true", help="the rules alone, without the synthetic pose prior")
    parser.add_argument(
        "--model-fit", action="store_true", help="hands nobody names: fingers read from the fitted 3-D model hand"
    )
    parser.add_argument(
        "--prior", type=Path, default=PRIOR_PATH, help="another pose prior file (train_gesture_prior.py)"
    )
    parser.add_argument("--figures", action="store_true", help="redraw docs/figures/gesture-eval-*.png")
    parser.add_argument(
        "--perception", action="append", default=[], metavar="KEY=VALUE",
        help="a perception profile setting for the landmarker (YAML value; repeatable)",
    )  # fmt: skip
    add_goal_arguments(parser)
    args = parser.parse_args()
    judge = Judge("gestures", args.goal)
    settings = {}
    for setting in args.perception:
        key, equals, value = setting.partition("=")
        if not equals:
            parser.error(f"--perception wants KEY=VALUE, got {setting!r}")
        settings[key] = yaml.safe_load(value)
    try:
        perception = PerceptionProfile.model_validate(settings)
    except ValueError as exc:  # pydantic's ValidationError is a ValueError
        parser.error(f"--perception: {exc}")
    stop_without_shared_data("gestures")
    rules = RuleRecognizer(
        use_world=args.world, use_prior=not args.no_prior, prior_file=args.prior, use_model_fit=args.model_fit
    )
    recognizer: PoseRecognizer = TrainedRecognizer(load_model(args.model), rules) if args.model else rules
    kazuhito = bench_kazuhito(recognizer, judge)
    print()
    counts, _ = bench_webcam(recognizer, perception, judge)
    print()
    bench_videos(recognizer, perception)
    print()
    judge.at_most("video_false_commands", bench_video_commands(recognizer, perception), 0)
    print()
    bench_in_between(recognizer)
    if args.figures:
        name = "rules" if args.no_prior else "rules + prior"
        save_confusion_png(kazuhito, FIGURES / "gesture-eval-kazuhito.png", f"Kazuhito00 keypoint.csv ({name})")
        save_confusion_png(counts, FIGURES / "gesture-eval-webcam-counts.png", f"webcam-fingers: finger count ({name})")
        save_turned_back_png(FIGURES / "gesture-eval-kazuhito-turned-back.png")
        print(f"figures written to {FIGURES}")
    return judge.verdict()


if __name__ == "__main__":
    raise SystemExit(main())
