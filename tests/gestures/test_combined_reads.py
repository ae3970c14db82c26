"""Several readings of one still combined into one pose (classify --augment): who wins, and who is reported."""

from __future__ import annotations

import numpy as np
import pytest

from controller.gestures.combined_reads import DIRECT, Reading, combine
from controller.messages import FingerStates, HandObservation, Pose, PoseEstimate, frozen_array

HAND = HandObservation("Right", 0.9, frozen_array(np.zeros((21, 3))))


def reading(view: str, pose: Pose, confidence: float, thumb: bool = False) -> Reading:
    fingers = FingerStates(thumb, False, False, False, False)
    return Reading(view, HAND, PoseEstimate(pose, confidence, fingers, (0.5, 0.5)))


def test_that_two_views_that_agree_outvote_the_image_own_reading() -> None:
    chosen = combine([
        reading(DIRECT, Pose.POINT_UP, 0.9),
        reading("upright", Pose.THUMBS_UP, 0.6, thumb=True),
        reading("crop", Pose.THUMBS_UP, 0.7, thumb=True),
    ])  # fmt: skip
    assert chosen.view == "crop" and chosen.estimate.pose == Pose.THUMBS_UP  # the surer of the two is reported
    assert chosen.estimate.fingers.thumb


def test_that_a_tie_and_a_weaker_rival_keep_the_image_own_reading() -> None:
    tie = [reading(DIRECT, Pose.FIST, 0.7), reading("upright", Pose.OPEN_PALM, 0.7)]
    assert combine(tie).view == DIRECT
    weaker = [reading(DIRECT, Pose.FIST, 0.8), reading("upright", Pose.OPEN_PALM, 0.6), reading("crop", Pose.FIST, 0.5)]
    assert combine(weaker).view == DIRECT


def test_that_readings_naming_no_pose_do_not_vote() -> None:
    readings = [reading(DIRECT, Pose.NONE, 1.0), reading("upright", Pose.NONE, 1.0), reading("crop", Pose.V_SIGN, 0.55)]
    assert combine(readings).estimate.pose == Pose.V_SIGN
    nothing = [reading(DIRECT, Pose.NONE, 0.4), reading("crop", Pose.NONE, 0.9)]
    assert combine(nothing).view == DIRECT
    assert combine([reading(DIRECT, Pose.NONE, 0.4), reading("crop", Pose.FIST, 0.6)]).view == "crop"


def test_that_no_reading_is_an_error() -> None:
    with pytest.raises(ValueError, match="at least one reading"):
        combine([])
