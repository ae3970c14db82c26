"""Static hand poses from landmarks: the shipped rule-based recogniser and the recogniser protocol.

A pose is a pattern of finger states (extended or curled, thumb to pinky) plus, for the pointing and
thumb poses, a direction in the image. Each pose's score is the probability that the fingers match
its pattern (the product of the per-finger probabilities from ``geometry.read_fingers``) times how
clearly it points the way it should. The best pose wins only if its score is at least
``MIN_POSE_SCORE``; otherwise the answer is ``Pose.NONE``: it never forces a pose.

Directions are the user's own: the user faces the camera, so their left is the image's right (+x in
the unmirrored image). ``point_left`` means the index finger points to the user's left.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from controller.gestures.geometry import (
    INDEX,
    THUMB,
    FingerReading,
    image_points_px,
    palm_center_norm,
    palm_width,
    read_fingers,
    sigmoid,
)
from controller.messages import FingerStates, FloatArray, HandObservation, Pose

MIN_POSE_SCORE = 0.5  # a pose is named only when more likely than not; below: Pose.NONE
# A palm narrower than this fraction of the hand's extent is seen exactly edge-on (or the landmarks
# have collapsed): its fingers cannot be read, so the answer is NONE.
MIN_PALM_FRACTION = 0.05
# A direction counts fully within DIRECTION_FULL_DEG of its axis, half at DIRECTION_HALF_DEG, and
# not at all from DIRECTION_ZERO_DEG: pointing diagonally is ambiguous, so it is never confident.
DIRECTION_FULL_DEG = 30.0
DIRECTION_HALF_DEG = 45.0
DIRECTION_ZERO_DEG = 60.0
# OK: the thumb and index tips touch; their distance in palm widths (index MCP to pinky MCP).
OK_TOUCH_MID = 0.45
OK_TOUCH_WIDTH = 0.08

# Finger patterns, thumb to pinky: True extended, False curled, None either.
Pattern = tuple[bool | None, bool | None, bool | None, bool | None, bool | None]
_PATTERNS: dict[Pose, tuple[Pattern, ...]] = {
    Pose.OPEN_PALM: ((None, True, True, True, True),),  # the thumb may rest against the index
    Pose.FIST: ((None, False, False, False, False),),  # thumb tucked, or out but not a thumbs-up/down
    Pose.THUMBS_UP: ((True, False, False, False, False),),
    Pose.THUMBS_DOWN: ((True, False, False, False, False),),
    Pose.POINT_UP: ((None, True, False, False, False),),
    Pose.V_SIGN: ((False, True, True, False, False),),
    Pose.THREE: ((False, True, True, True, False), (True, True, True, False, False)),
    Pose.OK: ((None, None, True, True, True),),
}
_POINTS = {  # image direction (x right, y down) of each pointing pose, from the user's point of view
    Pose.POINT_UP: (0.0, -1.0),
    Pose.POINT_DOWN: (0.0, 1.0),
    Pose.POINT_LEFT: (1.0, 0.0),  # the user's left is the image's right
    Pose.POINT_RIGHT: (-1.0, 0.0),
}


@dataclass(frozen=True, slots=True)
class PoseEstimate:
    """One hand's pose in one frame: the pose, how sure, the finger states and the palm centre."""

    pose: Pose
    confidence: float
    fingers: FingerStates
    center_norm: tuple[float, float]


class PoseRecognizer(Protocol):
    """Anything that names the pose of one hand; the rule-based default and trained models."""

    @property
    def name(self) -> str: ...

    def classify(self, hand: HandObservation, width_px: int, height_px: int) -> PoseEstimate: ...


def pattern_probability(reading: FingerReading, pattern: Pattern) -> float:
    """Probability that the fingers match ``pattern`` (fingers marked None are not counted)."""
    probability = 1.0
    for p, want in zip(reading.as_tuple(), pattern, strict=True):
        if want is None:
            continue
        probability *= p if want else 1.0 - p
    return probability


def direction_confidence(vector: FloatArray, target: tuple[float, float]) -> float:
    """1 when ``vector`` points along ``target`` (within 30 degrees), 0.5 at 45, 0 from 60 degrees."""
    norm = float(np.linalg.norm(vector))
    if norm == 0.0:
        return 0.0
    cosine = float(np.dot(vector, target)) / norm
    off_deg = float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))
    return float(np.interp(off_deg, [DIRECTION_FULL_DEG, DIRECTION_HALF_DEG, DIRECTION_ZERO_DEG], [1.0, 0.5, 0.0]))


def pose_scores(image_px: FloatArray, reading: FingerReading) -> dict[Pose, float]:
    """The score of every pose (not NONE) for one hand: finger pattern times direction."""
    best: dict[Pose, float] = {
        pose: max(pattern_probability(reading, p) for p in patterns) for pose, patterns in _PATTERNS.items()
    }
    thumb = image_px[THUMB[3]] - image_px[THUMB[1]]
    up, down = direction_confidence(thumb, (0.0, -1.0)), direction_confidence(thumb, (0.0, 1.0))
    thumb_only = best.pop(Pose.THUMBS_UP)
    best.pop(Pose.THUMBS_DOWN)
    best[Pose.THUMBS_UP] = thumb_only * up
    best[Pose.THUMBS_DOWN] = thumb_only * down
    # A fist is four curled fingers with the thumb anywhere except held out up or down.
    best[Pose.FIST] *= 1.0 - reading.thumb * max(up, down)
    index = image_px[INDEX[3]] - image_px[INDEX[0]]
    pointing = best.pop(Pose.POINT_UP)
    for pose, target in _POINTS.items():
        best[pose] = pointing * direction_confidence(index, target)
    width = palm_width(image_px)
    touch = float(np.linalg.norm(image_px[THUMB[3]] - image_px[INDEX[3]])) / width if width > 0 else np.inf
    best[Pose.OK] *= sigmoid((OK_TOUCH_MID - touch) / OK_TOUCH_WIDTH)
    return best


def decide(scores: dict[Pose, float], min_score: float = MIN_POSE_SCORE) -> tuple[Pose, float]:
    """The best-scoring pose and its score, or (NONE, 1 - best) when nothing reaches ``min_score``."""
    pose = max(scores, key=lambda p: scores[p])
    score = scores[pose]
    if score < min_score:
        return Pose.NONE, 1.0 - score
    return pose, score


@dataclass(frozen=True, slots=True)
class RuleRecognizer:
    """The shipped recogniser: finger geometry and direction rules, no training.

    ``use_world``: read the finger states from MediaPipe's metric 3-D world landmarks when the hand
    has them instead of the 2-D image landmarks. Off by default: on real webcam frames the image
    landmarks count fingers better (docs/gesture-eval.md); directions always come from the image.
    """

    use_world: bool = False
    min_score: float = MIN_POSE_SCORE
    name: str = "rules"

    def reading(self, hand: HandObservation, width_px: int, height_px: int) -> tuple[FloatArray, FingerReading]:
        """The hand's image points in pixels and its finger reading."""
        image_px = image_points_px(hand, width_px, height_px)
        finger_points = hand.world_m if (self.use_world and hand.world_m is not None) else image_px
        return image_px, read_fingers(finger_points)

    def classify(self, hand: HandObservation, width_px: int, height_px: int) -> PoseEstimate:
        image_px, reading = self.reading(hand, width_px, height_px)
        extent = float(np.ptp(image_px, axis=0).max())
        if extent <= 0.0 or palm_width(image_px) < MIN_PALM_FRACTION * extent:
            return PoseEstimate(Pose.NONE, 1.0, reading.states(), palm_center_norm(hand))
        pose, confidence = decide(pose_scores(image_px, reading), self.min_score)
        return PoseEstimate(pose, confidence, reading.states(), palm_center_norm(hand))


DEFAULT_RECOGNIZER = RuleRecognizer()


def classify_hand(hand: HandObservation, width_px: int, height_px: int) -> PoseEstimate:
    """The shipped default recogniser: the pose of one hand from its landmarks."""
    return DEFAULT_RECOGNIZER.classify(hand, width_px, height_px)
