"""Real hands turned in 3-D: pose accuracy against yaw, pitch and roll (issue 17).

    uv run python tools/bench/turned_hands.py                # judged (exit 1 on a miss), ~30 s once cached
    uv run python tools/bench/turned_hands.py --shape world  # the hands' shape: MediaPipe's world reading alone
    uv run python tools/bench/turned_hands.py --verbose      # also every view's figures per pose
    uv run python tools/bench/turned_hands.py --edge-on      # also the palm seen from its side (yaw ±75, ±90), reported

Why: strangers hold a thumbs-up, an OK or an open palm turned every way, and the held-out photos'
errors (thumbs-ups read as fists, palms side-on read as nothing) come from views the shared photos
hardly show. This instrument makes those views from REAL hands, not from the synthetic hand model the
recogniser's thresholds came from: the 3-D shape of every labelled shared photo's and still's hand
(the robustness bench's items and its cached IMAGE-mode readings of the unperturbed images,
tools/bench/robustness.py; ``lifted``: MediaPipe's image landmarks across the view, its metric world
landmarks' depth along it) is turned about the hand's centre (``synthetic_views.turned_view``:
yaw about the vertical axis, then pitch about the horizontal one, then roll in the image plane), seen
by a pinhole camera 0.5 m away (640x480 px), given 1.5 px of image noise and 1.5 mm of world noise,
and read by the shipped recogniser exactly as ``classify`` reads a hand (image landmarks normalised
to the image, the turned 3-D landmarks beside them as its world landmarks). Each view is also mirrored (a left hand for a
right one). Thumbs-downs are the thumbs-ups turned over (rolled 180 degrees more): real fists whose
thumb points down.

A turn can take the label away: a thumb turned past ``THUMB_VALID_DEG`` from straight up (down), in
3-D, no longer shows a thumbs-up (down); such views are reported, not judged. Each pose's figure at
no turn is printed as its baseline (lifted, it is the photo's reading but for the noise; with
``--shape world`` it is not: MediaPipe's world reading draws other finger proportions, robustness.py's
``turn0``).

``--edge-on`` also turns every hand to yaw ±75 and ±90 degrees (the palm seen from its side: an OK held
in profile to the camera, its ring edge-on or hidden behind the raised fingers), over the same pitches,
rolls and hands, and reports each pose's figure there, not judged.

Goals (judged): over the views users show (yaw up to 60 degrees, pitch and roll up to 30, either hand),
each pose right in at least ``GOAL`` of its judged views, and no fist, open palm or OK read as a
thumbs pose (``land`` / ``up`` from a hand that did not ask) in more than ``FALSE_THUMBS_GOAL`` of them.
"""

from __future__ import annotations

import argparse
from collections import Counter, defaultdict
from itertools import product

import numpy as np
from goals import Judge, add_goal_arguments, stop_without_shared_data
from robustness import items, landmarks, pose_group

from controller.gestures.geometry import THUMB
from controller.gestures.poses import DEFAULT_RECOGNIZER, PoseRecognizer, RuleRecognizer
from controller.gestures.synthetic_views import turned_view
from controller.messages import HandObservation, frozen_array
from controller.profile import PerceptionProfile

YAWS_DEG = (-60.0, -30.0, 0.0, 30.0, 60.0)
PITCHES_DEG = (-30.0, 0.0, 30.0)
ROLLS_DEG = (-30.0, 0.0, 30.0)
IMAGE_PX = (640, 480)
NOISE_PX = 1.5
WORLD_NOISE_M = 0.0015
THUMB_VALID_DEG = 55.0  # a thumb further than this from straight up (down) in 3-D shows no thumbs-up (down)
GOAL = 0.9
FALSE_THUMBS_GOAL = 0.01
SEED = 17
EDGE_ON_YAWS_DEG = (-90.0, -75.0, 75.0, 90.0)  # --edge-on: reported, not judged
Views = list[tuple[str, tuple[float, float, float], bool]]  # label, (yaw, pitch, roll), mirrored


def thumb_off_deg(world_m: np.ndarray, down: bool) -> float:
    """The 3-D angle between the thumb (MCP -> tip) and straight up (or down), in degrees."""
    thumb = world_m[THUMB[3]] - world_m[THUMB[1]]
    norm = float(np.linalg.norm(thumb))
    if norm == 0.0:
        return 180.0
    cosine = (thumb[1] if down else -thumb[1]) / norm  # y is down
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))


def observe(world_m: np.ndarray, handedness: str, turn: tuple[float, float, float], mirrored: bool,
            rng: np.random.Generator) -> tuple[HandObservation, np.ndarray]:  # fmt: skip
    """One real hand turned, seen and noised as ``classify`` would receive it; also its turned 3-D landmarks."""
    world = np.array(world_m, dtype=np.float64)
    if mirrored:
        world[:, 0] = -world[:, 0]
        handedness = "Left" if handedness == "Right" else "Right"
    yaw, pitch, roll = turn
    image_px, turned = turned_view(world, yaw, pitch_deg=pitch, roll_deg=roll)
    width, height = IMAGE_PX
    image_px = image_px + np.array([width / 2, height / 2]) + rng.normal(0.0, NOISE_PX, image_px.shape)
    image = np.column_stack((image_px[:, 0] / width, image_px[:, 1] / height, np.zeros(len(image_px))))
    noisy_world = turned + rng.normal(0.0, WORLD_NOISE_M, turned.shape)
    return HandObservation(handedness, 1.0, frozen_array(image), frozen_array(noisy_world)), turned


def lifted(image_px: np.ndarray, world_m: np.ndarray) -> np.ndarray:
    """A real hand's 3-D shape: MediaPipe's image landmarks across the view (scaled to metres), its world depth along it.

    MediaPipe's world reading draws the fingers' proportions unlike its image reading (outer over
    proximal phalanges, log ratio: median 0.55 against 0.20 on the shared open palms, OKs and Vs), so
    turning the world landmarks alone reads worse than the photo even unturned. Here the photo's own
    image landmarks (centred, scaled by the least-squares fit to the world ones) give the two axes the
    photo saw, the world landmarks only the depth it could not: unturned, the view is the photo's reading.
    """
    image = image_px - image_px.mean(axis=0)
    world = world_m - world_m.mean(axis=0)
    scale = float((image * world[:, :2]).sum() / max(float((image * image).sum()), 1e-12))
    return np.column_stack((scale * image, world[:, 2]))


def real_hands(shape: str = "lifted") -> list[tuple[str, str, np.ndarray, str]]:
    """(name, label, 3-D landmarks, handedness) of every labelled shared image MediaPipe found a hand in.

    ``shape``: "lifted" (``lifted``: the image reading with the world's depth) or "world" (MediaPipe's world reading).
    """
    all_items = items()
    original = landmarks("original", all_items, {}, PerceptionProfile())
    out = []
    for item in all_items:
        entry = original.get(item.name)
        if item.pose is None or entry is None or not entry["hands"]:
            continue
        hand = entry["hands"][0]
        if hand["world"] is None:
            continue
        world = np.asarray(hand["world"], dtype=np.float64)
        if shape == "lifted":
            image_px = np.asarray(hand["image"], dtype=np.float64)[:, :2] * (entry["w"], entry["h"])
            world = lifted(image_px, world)
        out.append((item.name, item.pose, world, hand["handedness"]))
        if item.pose == "thumbs_up":  # the same real hand turned over: a thumbs-down
            out.append((item.name + " (turned over)", "thumbs_down", world, hand["handedness"]))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--verbose", action="store_true", help="every view's figures per pose")
    parser.add_argument("--no-prior", action="store_true", help="the rules alone")
    parser.add_argument("--edge-on", action="store_true", help="also report the palm seen from its side (yaw ±75, ±90)")
    parser.add_argument("--shape", choices=("lifted", "world"), default="lifted",
                        help="the hands' 3-D shape: the image reading lifted by the world depth (default), or the world reading")  # fmt: skip
    add_goal_arguments(parser)
    args = parser.parse_args()
    stop_without_shared_data("turned_hands")
    judge = Judge("turned_hands", args.goal)
    recognizer: PoseRecognizer = RuleRecognizer(use_prior=False) if args.no_prior else DEFAULT_RECOGNIZER
    rng = np.random.default_rng(SEED)
    hands = real_hands(args.shape)
    turns = list(product(YAWS_DEG, PITCHES_DEG, ROLLS_DEG))
    right: Counter[tuple[str, str, float]] = Counter()  # (label, axis, angle) -> right
    seen: Counter[tuple[str, str, float]] = Counter()
    total: Counter[str] = Counter()
    correct: Counter[str] = Counter()
    mistakes: dict[str, Counter[str]] = defaultdict(Counter)
    unjudged: Counter[str] = Counter()
    baseline: Counter[str] = Counter()
    baseline_total: Counter[str] = Counter()
    for (_, label, world, handedness), turn, mirrored in product(hands, turns, (False, True)):
        read, valid = read_view(recognizer, label, world, handedness, turn, mirrored, rng)
        if not valid:
            unjudged[f"{label} -> {read}"] += 1
            continue
        ok = read == label
        total[label] += 1
        correct[label] += ok
        if not ok:
            mistakes[label][read] += 1
        if turn == (0.0, 0.0, 0.0):
            baseline[label] += ok
            baseline_total[label] += 1
        for axis, angle in zip(("yaw", "pitch", "roll"), turn, strict=True):
            seen[label, axis, angle] += 1
            right[label, axis, angle] += ok
    labels = sorted(total)
    print(f"turned_hands: {len(hands)} real hands x {len(turns)} turns x 2 hands (1.5 px, 1.5 mm noise)")
    for axis, angles in (("yaw", YAWS_DEG), ("pitch", PITCHES_DEG), ("roll", ROLLS_DEG)):
        print(f"\npose right against {axis} (over the other two axes and both hands):")
        print(f"  {'degrees':>8s} " + " ".join(f"{label:>11s}" for label in labels))
        for angle in angles:
            cells = [
                f"{right[label, axis, angle] / seen[label, axis, angle]:11.3f}"
                if seen[label, axis, angle]
                else f"{'-':>11s}"
                for label in labels
            ]
            print(f"  {angle:+8.0f} " + " ".join(cells))
    print("\nper pose: right of judged views (no turn: the baseline), the mistakes")
    for label in labels:
        base = f"{baseline[label] / baseline_total[label]:.3f}" if baseline_total[label] else "-"
        print(f"  {label:12s} {correct[label] / total[label]:.3f} of {total[label]:5d} (no turn {base}) "
              f"{dict(mistakes[label].most_common(4))}")  # fmt: skip
    if unjudged:
        print(f"  not judged (the thumb turned past {THUMB_VALID_DEG:.0f} degrees): {dict(unjudged.most_common(6))}")
    for label in labels:
        judge.at_least(f"pose_{label}", correct[label] / total[label], GOAL)
    innocent = [label for label in ("fist", "open_palm", "ok") if label in total]
    false_thumbs = sum(mistakes[label]["thumbs_up"] + mistakes[label]["thumbs_down"] for label in innocent)
    judge.at_most("false_thumbs", false_thumbs / max(sum(total[label] for label in innocent), 1), FALSE_THUMBS_GOAL)
    if args.verbose:
        for label in labels:
            print(label, {k: v for k, v in right.items() if k[0] == label})
    if args.edge_on:
        print_edge_on(recognizer, hands, rng)
    return judge.verdict()


def read_view(
    recognizer: PoseRecognizer, label: str, world: np.ndarray, handedness: str, turn: tuple[float, float, float],
    mirrored: bool, rng: np.random.Generator,
) -> tuple[str, bool]:  # fmt: skip
    """The pose group read of one real hand turned (a thumbs-down: turned over), and whether the view still shows its label."""
    over = label == "thumbs_down"
    yaw, pitch, roll = turn
    observation, turned = observe(world, handedness, (yaw, pitch, roll + (180.0 if over else 0.0)), mirrored, rng)
    read = pose_group(recognizer.classify(observation, *IMAGE_PX).pose.value)
    return read, not (label.startswith("thumbs") and thumb_off_deg(turned, over) > THUMB_VALID_DEG)


def print_edge_on(recognizer: PoseRecognizer, hands: list[tuple[str, str, np.ndarray, str]],
                  rng: np.random.Generator) -> None:  # fmt: skip
    """Each pose's figure with the palm seen from its side (``EDGE_ON_YAWS_DEG``, over the pitches, rolls and hands)."""
    right: Counter[tuple[str, float]] = Counter()
    seen: Counter[tuple[str, float]] = Counter()
    mistakes: dict[str, Counter[str]] = defaultdict(Counter)
    for (_, label, world, handedness), yaw, pitch, roll, mirrored in product(
        hands, EDGE_ON_YAWS_DEG, PITCHES_DEG, ROLLS_DEG, (False, True)
    ):
        read, valid = read_view(recognizer, label, world, handedness, (yaw, pitch, roll), mirrored, rng)
        if valid:
            seen[label, yaw] += 1
            right[label, yaw] += read == label
            if read != label:
                mistakes[label][read] += 1
    labels = sorted({label for label, _ in seen})
    print("\nedge-on (reported, not judged): pose right against yaw (over pitch, roll and both hands)")
    print(f"  {'degrees':>8s} " + " ".join(f"{label:>11s}" for label in labels))
    for yaw in EDGE_ON_YAWS_DEG:
        cells = [
            f"{right[label, yaw] / seen[label, yaw]:11.3f}" if seen[label, yaw] else f"{'-':>11s}" for label in labels
        ]
        print(f"  {yaw:+8.0f} " + " ".join(cells))
    for label in labels:
        judged = sum(seen[label, yaw] for yaw in EDGE_ON_YAWS_DEG)
        good = sum(right[label, yaw] for yaw in EDGE_ON_YAWS_DEG)
        print(f"  {label:12s} {good / judged:.3f} of {judged:5d} {dict(mistakes[label].most_common(4))}")


if __name__ == "__main__":
    raise SystemExit(main())
