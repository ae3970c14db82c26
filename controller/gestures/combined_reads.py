"""One pose from several readings of the same hand in a still image (``classify --augment``, issue 17).

Each reading (the image's own and those of its transformed copies, controller/perception/rereads.py)
is classified; the pose whose readings' confidences sum highest wins. Readings that name no pose
(``none``) do not vote: a view that loses the hand's shape should not outvote the ones that see it.
A tie, or no reading naming a pose, keeps the image's own reading. Of the winning pose's readings the
surest one is reported (its finger states and centre), so the output stays one reading, not a blend.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from controller.gestures.poses import PoseRecognizer
from controller.messages import HandObservation, Pose, PoseEstimate

DIRECT = "direct"  # the name of the image's own reading


@dataclass(frozen=True)
class Reading:
    """One reading of a hand: which view read it, the hand mapped to the original image, its pose."""

    view: str
    hand: HandObservation
    estimate: PoseEstimate


def read_all(
    views: Sequence[tuple[str, HandObservation]], recognizer: PoseRecognizer, width_px: int, height_px: int
) -> list[Reading]:
    """Every (view, hand) classified in the original image's frame."""
    return [Reading(view, hand, recognizer.classify(hand, width_px, height_px)) for view, hand in views]


def combine(readings: Sequence[Reading]) -> Reading:
    """The reading whose pose has the highest summed confidence over the readings (the first reading is the image's own)."""
    if not readings:
        raise ValueError("combine needs at least one reading")
    votes: dict[Pose, float] = {}
    for reading in readings:
        if reading.estimate.pose != Pose.NONE:
            votes[reading.estimate.pose] = votes.get(reading.estimate.pose, 0.0) + reading.estimate.confidence
    own = readings[0]
    if not votes or votes.get(own.estimate.pose, -1.0) >= max(votes.values()):
        return own
    winner = max(votes, key=lambda pose: votes[pose])
    return max((r for r in readings if r.estimate.pose == winner), key=lambda r: r.estimate.confidence)
