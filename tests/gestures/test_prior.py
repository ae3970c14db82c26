"""The shipped pose prior: its synthetic training data, its input normalisation, its file, its role."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from gesture_hands import HEIGHT_PX, WIDTH_PX, observe

from controller.gestures.poses import RuleRecognizer
from controller.gestures.prior import PosePrior, canonical_features, shipped_prior
from controller.gestures.synthetic_views import (
    FAMILIES,
    FOCAL_PX,
    in_between_views,
    sample_views,
    turned_view,
)
from controller.messages import FingerStates, HandObservation, Pose, frozen_array

FAMILY_OF = {Pose.OPEN_PALM: "open", Pose.FIST: "fist", Pose.THUMBS_UP: "fist", Pose.THUMBS_DOWN: "fist"}


def _family(pose: Pose) -> str:
    return "point" if pose.value.startswith("point_") else FAMILY_OF.get(pose, "other")


def _hand(points_px: np.ndarray) -> HandObservation:
    return HandObservation("Right", 1.0, frozen_array(np.column_stack((points_px, np.zeros(21)))))


def test_that_synthetic_views_are_reproducible_and_cover_every_family() -> None:
    families, points = sample_views(200, seed=7)
    again_families, again_points = sample_views(200, seed=7)
    assert families == again_families
    assert all(np.array_equal(a, b) for a, b in zip(points, again_points, strict=True))
    assert set(families) == set(FAMILIES) and points[0].shape == (21, 2)
    assert not np.array_equal(points[0], sample_views(1, seed=8)[1][0])


def test_that_a_turned_view_keeps_the_hands_shape_and_shows_a_palm_edge_on_at_90_degrees() -> None:
    hand = observe("open_palm")
    world = np.asarray(hand.world_m)
    front, unturned = turned_view(world, 0.0)
    assert np.allclose(unturned, world)
    assert np.allclose(front, FOCAL_PX * world[:, :2] / (world[:, 2:3] + 0.5))
    side_px, turned = turned_view(world, 90.0)
    distances = np.linalg.norm(world[:, None] - world[None], axis=2)
    assert np.allclose(np.linalg.norm(turned[:, None] - turned[None], axis=2), distances)  # a rigid turn
    knuckles = [5, 9, 13, 17]  # nearly in a line across the palm: edge-on, they stack up in x
    assert np.ptp(side_px[knuckles, 0]) < 0.35 * np.ptp(front[knuckles, 0])


def test_that_canonical_features_ignore_position_size_roll_and_mirror_image() -> None:
    points = sample_views(1, seed=3)[1][0]
    a = math.radians(130.0)
    roll = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    moved = 2.5 * points @ roll.T + np.array([300.0, -40.0])
    mirrored = points * np.array([-1.0, 1.0])
    reference = canonical_features(points)
    assert np.allclose(canonical_features(moved), reference)
    assert np.allclose(canonical_features(mirrored), reference)
    upright = reference.reshape(21, 2)
    assert upright[9, 0] == pytest.approx(0.0, abs=1e-9) and upright[9, 1] < 0.0  # wrist -> middle knuckle is up
    assert upright[5, 0] > upright[17, 0]  # index knuckle on the right


def test_that_the_shipped_prior_names_unseen_synthetic_hands() -> None:
    families, points = sample_views(400, seed=99)  # neither the training nor the test seed of the tool
    prior = shipped_prior()
    guesses = [max((p := prior.probabilities(q)), key=p.__getitem__) for q in points]
    right = sum(g == f for g, f in zip(guesses, families, strict=True))
    assert right / len(families) > 0.9


def test_that_the_prior_decides_only_what_the_rules_leave_undecided() -> None:
    rules_only = RuleRecognizer(use_prior=False)
    with_prior = RuleRecognizer()
    for name in ("open_palm", "fist", "v_sign", "ok", "index_only", "shaka"):
        hand = observe(name, roll_deg=20.0)
        assert with_prior.classify(hand, WIDTH_PX, HEIGHT_PX) == rules_only.classify(hand, WIDTH_PX, HEIGHT_PX)
    families, points = sample_views(600, seed=11)
    named = []
    for family, image_px in zip(families, points, strict=True):
        hand = _hand(image_px)
        if rules_only.classify(hand, 1, 1).pose == Pose.NONE:
            estimate = with_prior.classify(hand, 1, 1)
            if estimate.pose != Pose.NONE:
                assert estimate.confidence >= 0.5
                if estimate.pose in (Pose.THUMBS_UP, Pose.THUMBS_DOWN):  # the rules read the thumb out of a fist
                    assert estimate.fingers == FingerStates(True, False, False, False, False)
                named.append(_family(estimate.pose) == family)
    assert len(named) >= 20  # the rules leave many synthetic views undecided ...
    assert sum(named) / len(named) > 0.8  # ... and the prior names most of them right


def test_that_a_prior_survives_its_json_and_a_broken_one_is_refused() -> None:
    prior = shipped_prior()
    again = PosePrior.from_json(prior.to_json({"note": "test"}))
    points = sample_views(5, seed=4)[1]
    for q in points:
        p, r = prior.probabilities(q), again.probabilities(q)
        assert p.keys() == r.keys() and all(abs(p[k] - r[k]) < 1e-4 for k in p)
    with pytest.raises(ValueError, match="not a handpilot-pose-prior"):
        PosePrior.from_json({"format": "handpilot-gesture-mlp", "version": 1})
    broken = prior.to_json({})
    broken["weights"] = broken["weights"][1:]
    broken["biases"] = broken["biases"][1:]
    with pytest.raises(ValueError, match="layer shapes"):
        PosePrior.from_json(broken)


def test_that_the_prior_adds_few_poses_to_in_between_hands() -> None:
    # Hands with a finger half bent should stay NONE; the prior must not name many more than the rules do.
    def named(recognizer: RuleRecognizer) -> int:
        return sum(
            (e := recognizer.classify(_hand(points), 1, 1)).pose != Pose.NONE and e.confidence >= 0.6
            for points in in_between_views(150, seed=21)
        )

    assert named(RuleRecognizer()) <= named(RuleRecognizer(use_prior=False)) + 0.15 * 150


def test_that_another_prior_file_can_be_used(tmp_path: Path) -> None:
    data = shipped_prior().to_json({"note": "always says other"})
    other = data["families"].index("other")
    data["biases"][-1] = [100.0 if k == other else -100.0 for k in range(len(data["families"]))]
    path = tmp_path / "prior.json"
    path.write_text(json.dumps(data))
    mute = RuleRecognizer(prior_file=path)
    rules_only = RuleRecognizer(use_prior=False)
    for image_px in sample_views(150, seed=12)[1]:
        hand = _hand(image_px)
        assert mute.classify(hand, 1, 1) == rules_only.classify(hand, 1, 1)
