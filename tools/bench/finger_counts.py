"""Finger counts shown with any fingers: all 32 subsets of extended fingers, turned, on varied and real hands (issue 17).

    uv run python tools/bench/finger_counts.py             # judged (exit 1 on a miss), ~1-2 min
    uv run python tools/bench/finger_counts.py --verbose   # also each subset's mistakes

Why: people count on their fingers in many ways (3 = thumb + index + middle, or index + middle + ring, or
thumb + index + pinky; 2 = the "call me" thumb + pinky or the "L" thumb + index; 1 = the thumb or the pinky
alone). The held-out finger-counting photos show the count with such fingers, our own mostly with the usual
ones. This instrument shows every one of the 32 subsets of extended fingers, the others curled:
- on hands that are not the model hand: per seed a build drawn as ``synth --hand-variation 0.15`` draws it
  (``hand_body.varied_body``), and the builds of real hands (``hand_body.body_from_landmarks``, as
  ``synth --hand FILE`` takes them) from MediaPipe's world landmarks of shared open-palm photos;
- posed with joint angles drawn per hand (extended nearly straight, curled into the palm) and then
  coupled as a real hand couples its fingers (``coupled``): a finger shares part of its neighbours'
  flexion (the middle and ring fingers most: their tendons are joined), so a ring finger raised alone
  stays part bent and a middle finger curled between raised neighbours cannot curl fully;
- a curled thumb folded over the curled fingers nearest it, or across the palm when no finger is curled;
- palm to the camera, turned (yaw +-45, pitch +-20, roll +-20 degrees), either hand, seen by a pinhole
  camera 0.5 m away (640x480 px), 1.5 px image noise and 1.5 mm world noise, and read by the shipped
  recogniser exactly as ``classify`` reads a hand (the turned 3-D landmarks as its world landmarks).
The count read is the number of fingers the reading calls extended (``PoseEstimate.fingers``), as the
daemon and the webcam-fingers figure count them.

Goals (judged): for every count 0..5, the count read right in at least ``GOAL`` of its views. Reported:
each subset's figure and the confusion of count truth -> count read.
"""

from __future__ import annotations

import argparse
from collections import Counter, defaultdict
from itertools import product

import numpy as np
from goals import Judge, add_goal_arguments, stop_without_shared_data
from turned_hands import observe as observe_turned
from turned_hands import real_hands

from controller.gestures.poses import DEFAULT_RECOGNIZER, PoseRecognizer, RuleRecognizer
from controller.hands.hand_body import HandBody, body_from_landmarks, body_landmarks_m, varied_body
from controller.hands.hand_model import FINGERS, HandShape
from controller.messages import FloatArray, HandObservation

NAMES = ("thumb", "index", "middle", "ring", "pinky")
SUBSETS = tuple(product((False, True), repeat=5))  # thumb..pinky extended
YAWS_DEG = (-45.0, 0.0, 45.0)
PITCHES_DEG = (-20.0, 0.0, 20.0)
ROLLS_DEG = (-20.0, 0.0, 20.0)
IMAGE_PX = (640, 480)
HAND_VARIATION = 0.15
VARIED_HANDS = 8
REAL_HANDS = 8
GOAL = 0.95
SEED = 23
# Joint flexion (MCP, PIP, DIP) ranges, degrees: a raised finger nearly straight, a curled one in the palm.
EXTENDED_DEG = ((-10.0, 20.0), (0.0, 15.0), (0.0, 10.0))
CURLED_DEG = ((60.0, 90.0), (80.0, 105.0), (45.0, 70.0))
# The share of its neighbours' flexion a finger takes on (index..pinky): the middle and ring fingers move
# least independently (their extensor tendons are joined by the juncturae tendinum, their deep flexors
# share a muscle belly), the index (its own extensor) and little finger most (Haeger-Ross & Schieber 2000).
COUPLING = {"index": 0.1, "middle": 0.25, "ring": 0.35, "pinky": 0.15}
NEIGHBOURS = {"index": ("middle",), "middle": ("index", "ring"), "ring": ("middle", "pinky"), "pinky": ("ring",)}
# The palm to the camera, fingers up: the hand frame (+y fingers, +z out of the palm) in camera axes (y down, z away).
TO_CAMERA = np.diag([1.0, -1.0, -1.0])


def coupled(flex: dict[str, tuple[float, float, float]]) -> dict[str, tuple[float, float, float]]:
    """Each finger's joint angles moved ``COUPLING`` of the way towards its neighbours' mean (``NEIGHBOURS``)."""
    out = {}
    for finger in FINGERS:
        near = np.mean([flex[n] for n in NEIGHBOURS[finger]], axis=0)
        own = np.asarray(flex[finger])
        mcp, pip, dip = (float(v) for v in own + COUPLING[finger] * (near - own))
        out[finger] = (mcp, pip, dip)
    return out


def folded_thumb(points: FloatArray, curled: list[int]) -> FloatArray:
    """The thumb (MCP, IP, tip) folded over the middle phalanges of the curled fingers nearest it, else across the palm.

    ``points``: a right hand's landmarks in the hand frame; ``curled``: the curled fingers' numbers (0 index).
    The thumb holds down at most two of them (those on its side); with none curled its tip lies in
    front of the middle and ring knuckles, as a four is shown.
    """
    front_m = np.array([0.0, 0.0, 0.012])  # the thumb lies on the fingers or the palm, not in them
    held = curled[:2]
    if held:
        rows = [5 + 4 * f + j for f in held for j in (1, 2)]
        tip = points[rows].mean(axis=0) + front_m
    else:
        tip = 0.5 * (points[9] + points[13]) + np.array([0.0, -0.01, 0.02])
    mcp = points[1] + 0.5 * (points[5] - points[1]) + np.array([0.006, 0.0, 0.012])
    joint = 0.5 * (mcp + tip) + np.array([0.008, 0.0, 0.01])
    return np.vstack([mcp, joint, tip])


def counting_hand(body: HandBody, subset: tuple[bool, ...], rng: np.random.Generator) -> FloatArray:
    """A right hand of ``body`` showing ``subset`` (thumb..pinky extended), hand frame, metres, about the palm centre."""
    flex = {}
    for finger, extended in zip(FINGERS, subset[1:], strict=True):
        ranges = EXTENDED_DEG if extended else CURLED_DEG
        mcp, pip, dip = (float(rng.uniform(lo, hi)) for lo, hi in ranges)
        flex[finger] = (mcp, pip, dip)
    thumb_flex = (float(rng.uniform(0.0, 20.0)), float(rng.uniform(0.0, 20.0)), float(rng.uniform(0.0, 15.0)))
    shape = HandShape(coupled(flex), thumb_flex_deg=thumb_flex, thumb_abduction_deg=float(rng.uniform(25.0, 70.0)))
    points = body_landmarks_m(body, shape, float(rng.uniform(0.85, 1.15)))
    if not subset[0]:
        points[2:5] = folded_thumb(points, [f for f in range(4) if not subset[1 + f]])
    return points


def observe(
    hand_m: FloatArray, turn: tuple[float, float, float], mirrored: bool, rng: np.random.Generator
) -> HandObservation:
    """The hand turned from palm-to-camera, seen and noised as ``classify`` would receive it (world landmarks too)."""
    observation, _ = observe_turned(hand_m @ TO_CAMERA.T, "Right", turn, mirrored, rng)
    return observation


def bodies() -> list[HandBody]:
    """``VARIED_HANDS`` drawn builds and ``REAL_HANDS`` real ones (shared open palms, spread over the set)."""
    out = [varied_body(HAND_VARIATION, np.random.default_rng([seed, 2])) for seed in range(VARIED_HANDS)]
    palms = [(name, world, hand) for name, label, world, hand in real_hands() if label == "open_palm"]
    for name, world, handedness in palms[:: max(len(palms) // REAL_HANDS, 1)][:REAL_HANDS]:
        out.append(body_from_landmarks(world, handedness, name))
    return out


def label(subset: tuple[bool, ...]) -> str:
    """The subset's extended fingers by name, e.g. ``thumb+pinky``."""
    return "+".join(n for n, e in zip(NAMES, subset, strict=True) if e) or "none (fist)"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--verbose", action="store_true", help="each subset's mistakes")
    parser.add_argument("--no-prior", action="store_true", help="the rules alone")
    add_goal_arguments(parser)
    args = parser.parse_args()
    stop_without_shared_data("finger_counts")
    judge = Judge("finger_counts", args.goal)
    recognizer: PoseRecognizer = RuleRecognizer(use_prior=False) if args.no_prior else DEFAULT_RECOGNIZER
    rng = np.random.default_rng(SEED)
    builds = bodies()
    turns = list(product(YAWS_DEG, PITCHES_DEG, ROLLS_DEG))
    confusion: Counter[tuple[int, int]] = Counter()
    right: Counter[tuple[bool, ...]] = Counter()
    seen: Counter[tuple[bool, ...]] = Counter()
    wrong_fingers: dict[tuple[bool, ...], Counter[str]] = defaultdict(Counter)
    width, height = IMAGE_PX
    for subset, body in product(SUBSETS, builds):
        for turn, mirrored in product(turns, (False, True)):
            hand = counting_hand(body, subset, rng)
            states = recognizer.classify(observe(hand, turn, mirrored, rng), width, height).fingers.as_dict()
            read = tuple(states[n] for n in NAMES)
            truth_count, read_count = sum(subset), sum(read)
            confusion[truth_count, read_count] += 1
            seen[subset] += 1
            right[subset] += truth_count == read_count
            for name, want, got in zip(NAMES, subset, read, strict=True):
                if want != got:
                    wrong_fingers[subset][f"{name} {'missed' if want else 'added'}"] += 1
    print(f"finger_counts: 32 subsets x {len(builds)} hands ({VARIED_HANDS} varied {HAND_VARIATION:g}, "
          f"{len(builds) - VARIED_HANDS} real) x {len(turns)} turns x 2 hands (1.5 px, 1.5 mm noise)")  # fmt: skip
    print("\ncount right per subset (thumb..pinky extended), the fingers read wrong:")
    for subset in sorted(SUBSETS, key=lambda s: (sum(s), s[::-1])):
        mistakes = dict(wrong_fingers[subset].most_common(3 if args.verbose else 2))
        print(
            f"  {sum(subset)}  {label(subset):28s} {right[subset] / seen[subset]:.3f} of {seen[subset]:4d}  {mistakes}"
        )
    print("\ncount truth -> count read:")
    print("  truth " + " ".join(f"{n:>6d}" for n in range(6)))
    for truth in range(6):
        print(f"  {truth:5d} " + " ".join(f"{confusion[truth, read]:6d}" for read in range(6)))
    for truth in range(6):
        total = sum(confusion[truth, read] for read in range(6))
        judge.at_least(f"count_{truth}", confusion[truth, truth] / total, GOAL)
    return judge.verdict()


if __name__ == "__main__":
    raise SystemExit(main())
