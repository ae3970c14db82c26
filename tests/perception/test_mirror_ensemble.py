"""The IMAGE-mode mirror ensemble: each hand comes from the view MediaPipe is surer of; video mode is untouched."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from controller.messages import HandObservation, frozen_array
from controller.perception.landmarker import Landmarker, merge_mirror_views
from controller.perception.sources import VideoFileSource
from controller.profile import Profile


def _hand(center_x: float, score: float, handedness: str = "Right") -> HandObservation:
    """A hand whose 21 landmarks spread 0.1 around (center_x, 0.5)."""
    offsets = np.linspace(-0.05, 0.05, 21)
    return HandObservation(handedness, score, frozen_array(np.c_[center_x + offsets, 0.5 + offsets, np.zeros(21)]))


def _same(hands: list[HandObservation], expected: list[HandObservation]) -> bool:
    return len(hands) == len(expected) and all(h is e for h, e in zip(hands, expected, strict=True))


def test_that_the_surer_view_of_the_same_hand_wins() -> None:
    direct, mirrored, surer_direct = _hand(0.30, 0.90), _hand(0.31, 0.95, "Left"), _hand(0.30, 0.97)
    assert _same(merge_mirror_views([direct], [mirrored]), [mirrored])
    assert _same(merge_mirror_views([surer_direct], [mirrored]), [surer_direct])


def test_that_the_mirror_adds_no_hand_beside_one_found_but_stands_in_when_none_was() -> None:
    direct, elsewhere = _hand(0.2, 0.80), _hand(0.8, 0.99)
    assert _same(merge_mirror_views([direct], [elsewhere]), [direct])
    assert _same(merge_mirror_views([], [elsewhere]), [elsewhere])
    assert _same(merge_mirror_views([direct], []), [direct])


def _sample(shared_data: Path, name: str) -> np.ndarray:
    image = cv2.imread(str(shared_data / "images" / "mediapipe-samples" / name))
    assert image is not None
    return image


def test_that_image_mode_keeps_the_view_with_the_higher_handedness_confidence(
    shared_data: Path, model_path: Path, profile: Profile
) -> None:
    plain = profile.perception.model_copy(update={"image_mirror_ensemble": False})
    ensemble = profile.perception.model_copy(update={"image_mirror_ensemble": True})
    # thumbs-up.png: the direct view is surer; hand_thumb_up.jpg: its mirror is (checked with MediaPipe 1.2.3).
    for name in ("thumbs-up.png", "hand_thumb_up.jpg"):
        image = _sample(shared_data, name)
        with Landmarker(plain, mode="image") as landmarker:
            (direct,) = landmarker.detect(image, 0.0).hands
            (seen_mirrored,) = landmarker.detect(np.ascontiguousarray(image[:, ::-1]), 0.0).hands
        with Landmarker(ensemble, mode="image") as landmarker:
            (hand,) = landmarker.detect(image, 0.0).hands
        mirrored_back = np.c_[1.0 - seen_mirrored.image[:, 0], seen_mirrored.image[:, 1:]]
        expected = direct.image if direct.score >= seen_mirrored.score else mirrored_back
        assert np.abs(hand.image - expected).max() < 1e-5, name
        assert hand.score == max(direct.score, seen_mirrored.score)
        assert hand.handedness == direct.handedness  # the mirror's label is mirrored back
    assert not np.allclose(direct.image, mirrored_back, atol=1e-3)  # the two views really differ


def test_that_video_mode_ignores_the_mirror_ensemble(shared_data: Path, model_path: Path, profile: Profile) -> None:
    results: dict[bool, list[np.ndarray]] = {}
    for enabled in (False, True):
        perception = profile.perception.model_copy(update={"image_mirror_ensemble": enabled})
        with (
            VideoFileSource(shared_data / "video" / "open_hand_moving_640x360.mp4") as source,
            Landmarker(perception, mode="video") as landmarker,
        ):
            frames = [landmarker.detect(c.image_bgr, c.t_s, c.index) for c, _ in zip(source, range(40), strict=False)]
        results[enabled] = [np.array([h.image for h in f.hands]) for f in frames]
    assert sum(len(hands) for hands in results[True]) > 0
    assert all(np.array_equal(a, b) for a, b in zip(results[False], results[True], strict=True))
