"""Real hands turned in 3-D (issue 17): MediaPipe's world landmarks of shared photos, seen from other sides.

A thumbs-up pitched away from the camera keeps its thumb held out in 3-D while the image lays it over
the fist; the recogniser reads the thumb from both (poses.thumb_cues). The fists stay fists.
"""

from __future__ import annotations

import csv
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest

from controller.gestures.geometry import thumb_3d
from controller.gestures.poses import classify_hand
from controller.gestures.synthetic_views import turned_view
from controller.messages import FloatArray, HandObservation, frozen_array
from controller.perception.landmarker import Landmarker
from controller.perception.model import bundle_problem, cached_model_path
from controller.profile import Profile
from controller.shared_data import SHARED_DATA, shared_data_missing

WIDTH_PX, HEIGHT_PX = 640, 480
YAWS_DEG = (-30.0, 0.0, 30.0)


def _shared(folder: str) -> Path:
    """A folder of the shared data, skipping (saying why) without it or without the landmarker model."""
    path = SHARED_DATA / "images" / folder
    missing = shared_data_missing(path)
    if missing:
        pytest.skip(missing)
    problem = bundle_problem(cached_model_path())
    if problem is not None:
        pytest.skip(f"no hand landmarker bundle ({problem}; run `uv run handpilot setup`)")
    return path


def _world_landmarks(images: list[Path], profile: Profile) -> list[FloatArray]:
    """MediaPipe's world landmarks of each photo's first hand (photos without one left out), as classify reads them."""
    worlds = []
    with Landmarker(profile.perception, mode="image") as landmarker:
        for path in images:
            image = cv2.imread(str(path))
            assert image is not None, path
            frame = landmarker.detect(image, 0.0)
            if frame.hands and frame.hands[0].world_m is not None:
                worlds.append(np.asarray(frame.hands[0].world_m))
    return worlds


def _seen(world_m: FloatArray, yaw_deg: float, pitch_deg: float, roll_deg: float, mirrored: bool) -> HandObservation:
    """The real hand turned and seen by a 640x480 pinhole camera, with its turned world landmarks (as classify gets them)."""
    world = np.array(world_m)
    if mirrored:  # a left hand for a right one
        world[:, 0] = -world[:, 0]
    image_px, turned = turned_view(world, yaw_deg, pitch_deg=pitch_deg, roll_deg=roll_deg)
    image = np.column_stack(
        ((image_px[:, 0] + WIDTH_PX / 2) / WIDTH_PX, (image_px[:, 1] + HEIGHT_PX / 2) / HEIGHT_PX, np.zeros(21))
    )
    return HandObservation("Left" if mirrored else "Right", 1.0, frozen_array(image), frozen_array(turned))


@pytest.fixture(scope="module")
def sample_thumbs() -> list[FloatArray]:
    folder = _shared("mediapipe-samples")
    worlds = _world_landmarks([folder / "thumbs-up.png", folder / "hand_thumb_up.jpg"], Profile())
    assert len(worlds) == 2
    return worlds


def _poses(worlds: list[FloatArray], pitch_deg: float, roll_deg: float) -> Counter[str]:
    return Counter(
        classify_hand(_seen(world, yaw, pitch_deg, roll_deg, mirrored), WIDTH_PX, HEIGHT_PX).pose.value
        for world in worlds
        for yaw in YAWS_DEG
        for mirrored in (False, True)
    )


@pytest.mark.parametrize(("roll_deg", "pose"), [(0.0, "thumbs_up"), (180.0, "thumbs_down")])
def test_that_a_real_thumbs_pose_pitched_away_from_the_camera_is_still_read(
    sample_thumbs: list[FloatArray], roll_deg: float, pose: str
) -> None:
    # Pitched 15 degrees (the image's thumb lies over the fist: the image-only reading named 4 of 12 fists).
    assert _poses(sample_thumbs, 15.0, roll_deg)[pose] == 12
    # Pitched 30 degrees (the thumb ~40 degrees from vertical in 3-D): the image-only reading named none.
    assert _poses(sample_thumbs, 30.0, roll_deg)[pose] >= 6
    # Towards the camera the image already showed it.
    assert _poses(sample_thumbs, -30.0, roll_deg)[pose] == 12


def test_that_real_fists_turned_any_way_are_no_thumbs_pose() -> None:
    folder = _shared("webcam-fingers")
    with (folder / "labels.csv").open(newline="") as handle:
        fists = [folder / row["filename"] for row in csv.DictReader(handle) if row["class"].startswith("0")]
    worlds = _world_landmarks(fists[:12], Profile())
    assert len(worlds) >= 10
    named: Counter[str] = Counter()
    for pitch_deg in (-30.0, 0.0, 30.0):
        named += _poses(worlds, pitch_deg, 0.0)
    assert named["thumbs_up"] + named["thumbs_down"] == 0, named
    assert named["fist"] >= 0.9 * sum(named.values()), named


def test_that_the_thumbs_3d_reading_is_the_same_from_any_side(sample_thumbs: list[FloatArray]) -> None:
    for world in sample_thumbs:
        front = thumb_3d(world)
        for yaw, pitch, roll in ((60.0, 0.0, 0.0), (0.0, 45.0, 0.0), (30.0, -30.0, 150.0)):
            _, turned = turned_view(world, yaw, pitch_deg=pitch, roll_deg=roll)
            assert thumb_3d(turned) == pytest.approx(front, abs=1e-9)
