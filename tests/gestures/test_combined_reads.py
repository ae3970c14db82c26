"""Several readings of one still combined into one pose (classify --augment): who wins, and who is reported."""

from __future__ import annotations

import numpy as np
import pytest

from controller.gestures.combined_reads import CONFLICT_JUMP, DIRECT, Reading, combine
from controller.messages import FingerStates, HandObservation, Pose, PoseEstimate, frozen_array

HAND = HandObservation("Right", 0.9, frozen_array(np.zeros((21, 3))))
WIDTH_PX, HEIGHT_PX = 640, 480


def reading(
    view: str, pose: Pose, confidence: float, thumb: bool = False, fingers: FingerStates | None = None,
    hand: HandObservation = HAND,
) -> Reading:  # fmt: skip
    states = fingers or FingerStates(thumb, False, False, False, False)
    return Reading(view, hand, PoseEstimate(pose, confidence, states, (0.5, 0.5)))


def _hand_moved_by(fraction_of_size: float) -> HandObservation:
    """A hand of 21 points 100 px across, moved right by ``fraction_of_size`` of that."""
    rng = np.random.default_rng(3)
    px = rng.uniform(0.0, 100.0, (21, 2))
    px[0], px[1] = (0.0, 0.0), (100.0, 100.0)  # its longer extent exactly 100 px
    px[:, 0] += 200.0 + 100.0 * fraction_of_size
    image = np.column_stack((px / (WIDTH_PX, HEIGHT_PX), np.zeros(21)))
    return HandObservation("Right", 0.9, frozen_array(image))


def test_that_two_views_that_agree_outvote_the_image_own_reading() -> None:
    readings = [
        reading(DIRECT, Pose.POINT_UP, 0.9),
        reading("wide", Pose.THUMBS_UP, 0.6, thumb=True),
        reading("other", Pose.THUMBS_UP, 0.7, thumb=True),
    ]
    chosen = combine(readings, WIDTH_PX, HEIGHT_PX)
    assert chosen.view == "other" and chosen.estimate.pose == Pose.THUMBS_UP  # the surer of the two is reported
    assert chosen.estimate.fingers.thumb


def test_that_a_tie_and_a_weaker_rival_keep_the_image_own_reading() -> None:
    tie = [reading(DIRECT, Pose.FIST, 0.7), reading("wide", Pose.OPEN_PALM, 0.7)]
    assert combine(tie, WIDTH_PX, HEIGHT_PX).view == DIRECT
    weaker = [reading(DIRECT, Pose.FIST, 0.8), reading("wide", Pose.OPEN_PALM, 0.6), reading("other", Pose.FIST, 0.5)]
    assert combine(weaker, WIDTH_PX, HEIGHT_PX).view == DIRECT


def test_that_readings_naming_no_pose_do_not_vote() -> None:
    readings = [reading(DIRECT, Pose.NONE, 1.0), reading("wide", Pose.NONE, 1.0), reading("other", Pose.V_SIGN, 0.55)]
    assert combine(readings, WIDTH_PX, HEIGHT_PX).estimate.pose == Pose.V_SIGN
    nothing = [reading(DIRECT, Pose.NONE, 0.4), reading("wide", Pose.NONE, 0.9)]
    assert combine(nothing, WIDTH_PX, HEIGHT_PX).view == DIRECT
    assert (
        combine([reading(DIRECT, Pose.NONE, 0.4), reading("wide", Pose.FIST, 0.6)], WIDTH_PX, HEIGHT_PX).view == "wide"
    )


CLOSED = FingerStates(False, False, False, False, False)
OPEN = FingerStates(True, True, True, True, True)


def test_that_two_readings_drawing_different_hands_name_no_pose() -> None:
    far = [
        reading(DIRECT, Pose.FIST, 0.6, fingers=CLOSED, hand=_hand_moved_by(0.0)),
        reading("wide", Pose.OPEN_PALM, 0.9, fingers=OPEN, hand=_hand_moved_by(1.5 * CONFLICT_JUMP)),
    ]
    chosen = combine(far, WIDTH_PX, HEIGHT_PX)
    assert chosen.estimate.pose == Pose.NONE and chosen.estimate.confidence == 0.6  # the weaker reading's
    assert chosen.view == "wide" and chosen.estimate.fingers == OPEN  # still one reading's fingers
    near = [far[0], reading("wide", Pose.OPEN_PALM, 0.9, fingers=OPEN, hand=_hand_moved_by(0.5 * CONFLICT_JUMP))]
    assert combine(near, WIDTH_PX, HEIGHT_PX).estimate.pose == Pose.OPEN_PALM  # the same hand, its fingers reread
    three_apart = FingerStates(True, True, True, False, False)
    few = [far[0], reading("wide", Pose.THREE, 0.9, fingers=three_apart, hand=_hand_moved_by(1.5 * CONFLICT_JUMP))]
    assert combine(few, WIDTH_PX, HEIGHT_PX).estimate.pose == Pose.THREE  # 3 of 5 fingers apart: no conflict


def test_that_no_reading_is_an_error() -> None:
    with pytest.raises(ValueError, match="at least one reading"):
        combine([], WIDTH_PX, HEIGHT_PX)


def test_that_a_thumb_one_reading_sees_held_out_beats_a_surer_fist() -> None:
    hidden = [reading(DIRECT, Pose.FIST, 0.95), reading("wide", Pose.THUMBS_UP, 0.6, thumb=True)]
    chosen = combine(hidden, WIDTH_PX, HEIGHT_PX)
    assert chosen.view == "wide" and chosen.estimate.pose == Pose.THUMBS_UP and chosen.estimate.fingers.thumb
    down = [reading(DIRECT, Pose.THUMBS_DOWN, 0.55, thumb=True), reading("wide", Pose.FIST, 0.9)]
    assert combine(down, WIDTH_PX, HEIGHT_PX).estimate.pose == Pose.THUMBS_DOWN
    both = [*hidden, reading("other", Pose.THUMBS_DOWN, 0.7, thumb=True)]
    assert combine(both, WIDTH_PX, HEIGHT_PX).estimate.pose == Pose.THUMBS_DOWN  # the surer thumbs pose
    # only a fist gives way to a thumb: a pointing hand drawn with its thumb out is not a thumbs-up
    pointing = [reading(DIRECT, Pose.POINT_UP, 0.9), reading("wide", Pose.THUMBS_UP, 0.6, thumb=True)]
    assert combine(pointing, WIDTH_PX, HEIGHT_PX).estimate.pose == Pose.POINT_UP
    fist = [reading(DIRECT, Pose.FIST, 0.9), reading("wide", Pose.OPEN_PALM, 0.6)]
    assert combine(fist, WIDTH_PX, HEIGHT_PX).estimate.pose == Pose.FIST
