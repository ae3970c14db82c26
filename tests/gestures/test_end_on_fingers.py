"""Fingers the image sees end on (issue 17): read from the hand's 3-D landmarks where the image cannot tell.

A ring finger raised between curled neighbours stays part bent (its tendons are joined to theirs); with the
hand pitched towards the camera its outer phalanges point at the lens and the image draws it folded. The
3-D landmarks keep it straight (geometry.judged_finger). Only then is it raised, and never a finger
whose tip the thumb holds, that hardly reaches beyond its knuckle, or whose 3-D landmarks the image does not show.
(The other way, a finger curled and packed in 3-D: tests/gestures/test_turned_real_hands.py.)
"""

from __future__ import annotations

import numpy as np
import pytest

from controller.gestures.geometry import INDEX, RING, image_points_px, judged_finger, read_fingers
from controller.gestures.poses import classify_hand, pose_scores
from controller.gestures.synthetic_views import turned_view
from controller.hands.hand_model import HandShape, hand_landmarks_m
from controller.messages import FloatArray, HandObservation, Pose, frozen_array

WIDTH_PX, HEIGHT_PX = 640, 480
TO_CAMERA = np.diag([1.0, -1.0, -1.0])  # the hand frame (+y fingers, +z out of the palm) in camera axes
CURLED_DEG = (75.0, 95.0, 60.0)


def _hand(ring_deg: tuple[float, float, float]) -> FloatArray:
    """A right hand, palm to the camera, its ring finger at ``ring_deg`` and the other three curled (camera axes, m)."""
    shape = HandShape(
        {"index": CURLED_DEG, "middle": CURLED_DEG, "ring": ring_deg, "pinky": CURLED_DEG},
        thumb_flex_deg=(10.0, 10.0, 10.0),
    )
    return hand_landmarks_m(shape) @ TO_CAMERA.T


def _seen(world_m: FloatArray, pitch_deg: float, yaw_deg: float = 0.0) -> HandObservation:
    """The hand pitched (its top away from the camera for positive angles), as classify gets it (with its 3-D landmarks)."""
    image_px, turned = turned_view(world_m, yaw_deg, pitch_deg=pitch_deg)
    image = np.column_stack(
        ((image_px[:, 0] + WIDTH_PX / 2) / WIDTH_PX, (image_px[:, 1] + HEIGHT_PX / 2) / HEIGHT_PX, np.zeros(21))
    )
    return HandObservation("Right", 1.0, frozen_array(image), frozen_array(turned))


RAISED_RING_DEG = (30.0, 40.0, 25.0)  # raised, part bent by its curled neighbours


@pytest.mark.parametrize("pitch_deg", [-20.0, -30.0])
def test_that_a_raised_ring_finger_seen_end_on_is_counted(pitch_deg: float) -> None:
    hand = _seen(_hand(RAISED_RING_DEG), pitch_deg)
    assert read_fingers(image_points_px(hand, WIDTH_PX, HEIGHT_PX)).ring < 0.5  # the image alone: folded
    fingers = classify_hand(hand, WIDTH_PX, HEIGHT_PX).fingers
    assert (fingers.index, fingers.middle, fingers.ring, fingers.pinky) == (False, False, True, False)


def _ring_judged(world_m: FloatArray, hand: HandObservation) -> float:
    image_px = image_points_px(hand, WIDTH_PX, HEIGHT_PX)
    return judged_finger(image_px, world_m, RING, read_fingers(image_px).ring)


def test_that_a_ring_finger_the_thumb_holds_or_the_image_does_not_show_stays_curled() -> None:
    hand = _seen(_hand(RAISED_RING_DEG), -20.0)
    world = np.asarray(hand.world_m)
    assert _ring_judged(world, hand) >= 0.5
    held = np.array(world)
    held[4] = world[16] + np.array([0.0, 0.0, -0.01])  # the thumb's tip on the ring's, in front of it
    assert _ring_judged(held, hand) < 0.5
    elsewhere = np.array(world)
    elsewhere[13:17] += np.array([0.0, 0.08, 0.0])  # another guess than the image's
    assert _ring_judged(elsewhere, hand) < 0.5


def test_that_a_straight_finger_pointing_out_of_the_palm_is_not_raised() -> None:
    # Bent at its knuckle only, straight and pointing at the camera: its tip no further beyond the knuckle than a
    # relaxed finger's (MediaPipe's 3-D draws a fist's index so, seen end on); the image draws it folded.
    hand = _seen(_hand((80.0, 10.0, 10.0)), -10.0)
    world = np.asarray(hand.world_m)
    assert read_fingers(image_points_px(hand, WIDTH_PX, HEIGHT_PX)).ring < 0.5
    assert _ring_judged(world, hand) < 0.5


def test_that_an_open_palm_whose_image_lays_the_thumb_on_the_index_tip_is_no_ok() -> None:
    # The fingers crowded towards the camera, the image may draw the thumb's tip on the index's: the image
    # alone reads the ring of an OK; in 3-D the index reaches out as a palm's, so no ring closes.
    open_deg = (5.0, 5.0, 5.0)
    shape = HandShape({finger: open_deg for finger in ("index", "middle", "ring", "pinky")})
    hand = _seen(hand_landmarks_m(shape) @ TO_CAMERA.T, 0.0)
    image_px = np.array(image_points_px(hand, WIDTH_PX, HEIGHT_PX))
    image_px[3] = image_px[INDEX[3]] + 0.5 * (image_px[3] - image_px[INDEX[3]])
    image_px[4] = image_px[INDEX[3]] + np.array([2.0, 2.0])
    reading = read_fingers(image_px)
    assert pose_scores(image_px, reading)[Pose.OK] >= 0.5  # the image alone: an OK
    scores = pose_scores(image_px, reading, np.asarray(hand.world_m))
    assert scores[Pose.OK] < 0.5
    assert max(scores, key=scores.__getitem__) == Pose.OPEN_PALM
