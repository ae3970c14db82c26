"""The thumb-cue bench measures the thumb's bends, direction and reach as the hand's geometry has them."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "tools" / "bench"
if str(BENCH) not in sys.path:
    sys.path.insert(0, str(BENCH))

import thumb_cues  # noqa: E402  (tools/bench/thumb_cues.py, beside goals.py)


def _hand(thumb: list[tuple[float, float]]) -> np.ndarray:
    """A 2-D hand: wrist at 0, knuckles 1 up, palm 1 wide, fingers curled onto the knuckles, the thumb as given (CMC..tip)."""
    points = np.zeros((21, 2))
    for finger, x in zip(range(4), (0.5, 0.0, -0.25, -0.5), strict=True):
        base = 5 + 4 * finger
        points[base] = (x, 1.0)
        points[base + 1 : base + 4] = (x, 0.9)
    points[1:5] = thumb
    return points


def test_a_straight_thumb_along_the_hand_reads_unbent_and_its_reach_beyond_the_index_knuckle() -> None:
    cues = thumb_cues.thumb_candidates(_hand([(0.6, 0.2), (0.8, 0.6), (0.8, 1.2), (0.8, 1.6)]))
    assert cues["ip_bend_deg"] == pytest.approx(0.0, abs=1e-6)
    assert cues["along_cos"] == pytest.approx(1.0)
    assert cues["beyond_index"] == pytest.approx(0.6)  # tip 0.6 above the index knuckle, palm size 1


def test_a_thumb_bent_square_at_its_ip_joint_reads_ninety_degrees() -> None:
    cues = thumb_cues.thumb_candidates(_hand([(0.6, 0.2), (0.8, 0.6), (0.8, 1.2), (0.3, 1.2)]))
    assert cues["ip_bend_deg"] == pytest.approx(90.0)


def test_a_candidate_is_scored_by_the_at_risk_fists_inside_the_missed_thumbs_ups_range() -> None:
    def hand(clearance: float) -> thumb_cues.Hand:
        image = dict.fromkeys(thumb_cues.CUES, 0.0) | {"clearance": clearance}
        return thumb_cues.Hand("x", True, "fist", image, None)

    misses = [hand(0.6), hand(0.7)]
    assert thumb_cues.fists_inside(misses, [hand(0.4), hand(0.5)])[0] == 0
    inside, candidate = thumb_cues.fists_inside(misses, [hand(0.4), hand(0.65)])
    assert inside == 1 and "clearance" in candidate


def test_that_the_goal_counts_the_fists_read_as_either_thumbs_pose() -> None:
    image = dict.fromkeys(thumb_cues.CUES, 0.0)
    fists = [
        thumb_cues.Hand("video fist", True, read, image, None) for read in ("fist", "thumbs_up", "thumbs_down", "none")
    ]
    assert [h.read_as for h in thumb_cues.read_as_thumbs(fists)] == ["thumbs_up", "thumbs_down"]
