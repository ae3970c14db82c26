"""The robustness bench judges a cut or hidden image only for what it still shows (tools/bench/robustness.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parents[1] / "tools" / "bench"
if str(BENCH) not in sys.path:
    sys.path.insert(0, str(BENCH))

import robustness  # noqa: E402  (tools/bench/robustness.py, beside goals.py)

BOX = (0.0, 0.0, 100.0, 100.0)  # the hand's box, pixels of a 100 x 100 image
PIPS = (6, 10, 14, 18)


def _hand(moved: dict[int, tuple[float, float]]) -> robustness.Reading:
    """A reading of a 100 x 100 image: every landmark at (50, 30) but those ``moved`` (pixels)."""
    points = np.tile([50.0, 30.0, 0.0], (21, 1))
    for index, (x, y) in moved.items():
        points[index, :2] = (x, y)
    image = points / (100.0, 100.0, 1.0)
    return {"w": 100, "h": 100, "hands": [{"handedness": "Right", "image": image.tolist(), "world": None}]}


def _unjudged(perturbation: robustness.Cut | robustness.Occluder, pose: str, hand: robustness.Reading) -> bool:
    item = robustness.Item("test/hand", lambda: np.zeros((100, 100, 3), np.uint8), pose, None, BOX)
    poses, _ = robustness.cut_away(perturbation, [item], {item.name: hand}, {})
    return item.name in poses


def test_that_a_cut_taking_every_curled_finger_leaves_no_thumbs_up_or_fist_to_judge() -> None:
    cut_left = robustness.Cut("left", 0.2)  # everything left of x = 20 px (25 px with the margin) is gone
    all_cut = _hand({pip: (10.0, 50.0) for pip in PIPS})
    assert _unjudged(cut_left, "thumbs_up", all_cut)
    assert _unjudged(cut_left, "fist", all_cut)
    one_left = _hand({**{pip: (10.0, 50.0) for pip in PIPS[:3]}, PIPS[3]: (40.0, 50.0)})
    assert not _unjudged(cut_left, "thumbs_up", one_left)  # one curled finger in sight: still a thumbs-up
    assert not _unjudged(cut_left, "open_palm", all_cut)  # an open palm wants no finger curled


def test_that_a_bar_over_the_curled_fingers_still_judges_the_pose_beyond_it() -> None:
    bar = robustness.Occluder(0.55, 0.75)  # rows 55-75 px hidden
    hidden = _hand({pip: (50.0, 65.0) for pip in PIPS})
    assert not _unjudged(bar, "thumbs_up", hidden)  # an extended finger would show beyond the bar
    thumb_hidden = _hand({4: (50.0, 65.0)})
    assert _unjudged(bar, "thumbs_up", thumb_hidden)  # the thumb's tip defines the pose


def test_that_a_thumbs_up_turned_upside_down_is_judged_as_a_thumbs_down() -> None:
    from controller.messages import FingerStates, Pose, PoseEstimate

    class Reads:
        name = "fixed"

        def __init__(self, pose: Pose) -> None:
            self.pose = pose

        def classify(self, hand: object, width_px: int, height_px: int) -> PoseEstimate:
            return PoseEstimate(self.pose, 0.9, FingerStates(True, False, False, False, False), (0.5, 0.5))

    image = np.zeros((100, 100, 3), np.uint8)
    turned = robustness.upside_down(image, BOX)
    assert turned.shape == image.shape
    item = robustness.Item("test/hand", lambda: image, "thumbs_up", 1, BOX)  # its thumb: one finger
    readings = {item.name: _hand({})}
    for pose, right in ((Pose.THUMBS_DOWN, 1), (Pose.THUMBS_UP, 0)):
        scores = robustness.score("upside-down", readings, [item], Reads(pose), verbose=False)
        assert (scores.pose_right, scores.pose_total) == (right, 1)
    assert robustness.score("original", readings, [item], Reads(Pose.THUMBS_UP), verbose=False).pose_right == 1
