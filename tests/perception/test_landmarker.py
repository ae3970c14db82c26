"""The MediaPipe landmarker on real images and video: accuracy, handedness, detection rate."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from controller.messages import HandFrame, HandObservation
from controller.perception.landmarker import Landmarker
from controller.perception.sources import VideoFileSource
from controller.profile import Profile


def _image(shared_data: Path, name: str) -> np.ndarray:
    image = cv2.imread(str(shared_data / "images" / "mediapipe-samples" / name))
    assert image is not None
    return image


def test_that_thumbs_up_matches_mediapipes_own_expected_landmarks(
    shared_data: Path, model_path: Path, profile: Profile
) -> None:
    expected_file = shared_data / "images" / "mediapipe-samples" / "thumbs-up_expected_landmarks.csv"
    with expected_file.open() as handle:
        expected = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in csv.DictReader(handle)])
    with Landmarker(profile.perception, mode="image") as landmarker:
        frame = landmarker.detect(_image(shared_data, "thumbs-up.png"), 0.0)
    assert len(frame.hands) == 1
    hand = frame.hands[0]
    assert np.abs(hand.image - expected).max() < 0.05
    assert hand.world_m is not None and hand.world_m.shape == (21, 3)
    assert (frame.width_px, frame.height_px) == (1920, 1280)


def test_that_handedness_is_the_persons_own_hand_on_unmirrored_images(
    shared_data: Path, model_path: Path, profile: Profile
) -> None:
    with Landmarker(profile.perception, mode="image") as landmarker:
        right = landmarker.detect(_image(shared_data, "thumbs-up.png"), 0.0)  # a right hand, palm to camera
        left = landmarker.detect(_image(shared_data, "hand_thumb_up.jpg"), 0.0)  # a left hand, palm to camera
    assert [h.handedness for h in right.hands] == ["Right"]
    assert [h.handedness for h in left.hands] == ["Left"]


def test_that_the_mirrored_retry_maps_landmarks_and_handedness_back(
    shared_data: Path, model_path: Path, profile: Profile
) -> None:
    image = _image(shared_data, "thumbs-up.png")
    with Landmarker(profile.perception, mode="image") as landmarker:
        direct = landmarker.detect(image, 0.0).hands[0]
        retried = landmarker._retry(np.ascontiguousarray(image[:, ::-1, ::-1]))  # RGB of the mirrored photo
    assert len(retried) == 1
    # The mirrored photo shows a left hand; mapped back, it is the original right hand again.
    assert retried[0].handedness == "Left"
    assert np.abs(retried[0].image[:, :2] - np.c_[1.0 - direct.image[:, 0], direct.image[:, 1]]).max() < 0.03


def _centre_in_box(frame: HandFrame, box: tuple[float, float, float, float]) -> list[bool]:
    inside = []
    for hand in frame.hands:
        x_px = float(hand.image[:, 0].mean()) * frame.width_px
        y_px = float(hand.image[:, 1].mean()) * frame.height_px
        inside.append(box[0] <= x_px <= box[2] and box[1] <= y_px <= box[3])
    return inside


def test_that_the_labelled_hand_is_found_in_97_percent_of_webcam_frames_without_false_hands(
    shared_data: Path, model_path: Path, profile: Profile
) -> None:
    folder = shared_data / "images" / "webcam-fingers"
    with (folder / "labels.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 240
    found = false_hands = 0
    with Landmarker(profile.perception, mode="image") as landmarker:
        for index, row in enumerate(rows):
            image = cv2.imread(str(folder / row["filename"]))
            assert image is not None, row["filename"]
            frame = landmarker.detect(image, 0.0, index, row["filename"])
            box = (float(row["xmin"]), float(row["ymin"]), float(row["xmax"]), float(row["ymax"]))
            inside = _centre_in_box(frame, box)
            found += any(inside)
            false_hands += sum(not i for i in inside) + max(0, len(frame.hands) - 1)
    assert found / len(rows) >= 0.97, f"found the hand in {found}/{len(rows)} frames"
    assert false_hands == 0


def test_that_a_hand_is_found_in_every_frame_of_the_moving_hand_video(
    shared_data: Path, model_path: Path, profile: Profile
) -> None:
    frames = 0
    missing: list[int] = []
    with (
        VideoFileSource(shared_data / "video" / "open_hand_moving_640x360.mp4") as source,
        Landmarker(profile.perception, mode="video") as landmarker,
    ):
        for captured in source:
            frame = landmarker.detect(captured.image_bgr, captured.t_s, captured.index)
            frames += 1
            if len(frame.hands) != 1:
                missing.append(captured.index)
    assert frames == 202
    assert missing == []


def test_that_video_mode_accepts_repeated_timestamps(shared_data: Path, model_path: Path, profile: Profile) -> None:
    image = _image(shared_data, "hand_thumb_up.jpg")
    with Landmarker(profile.perception, mode="video") as landmarker:
        first = landmarker.detect(image, 1.0)
        again = landmarker.detect(image, 1.0)  # MediaPipe itself refuses a timestamp that does not increase
    assert first.hands and again.hands and again.t_s == 1.0


def test_that_a_closed_landmarker_and_a_wrong_image_are_refused(model_path: Path, profile: Profile) -> None:
    landmarker = Landmarker(profile.perception, mode="image")
    with pytest.raises(ValueError, match="BGR"):
        landmarker.detect(np.zeros((10, 10), dtype=np.uint8), 0.0)
    landmarker.close()
    landmarker.close()
    with pytest.raises(ValueError, match="closed"):
        landmarker.detect(np.zeros((10, 10, 3), dtype=np.uint8), 0.0)


def test_that_an_empty_image_has_no_hand(model_path: Path, profile: Profile) -> None:
    with Landmarker(profile.perception, mode="image") as landmarker:
        frame = landmarker.detect(np.full((240, 320, 3), 127, dtype=np.uint8), 2.5, 7, "grey")
    assert frame.hands == () and frame.t_s == 2.5 and frame.frame_index == 7 and frame.source == "grey"
    assert landmarker.retries_attempted == 1 and landmarker.retries_succeeded == 0


def test_that_a_huge_photo_is_read_downscaled_with_its_landmarks_where_they_were(
    shared_data: Path, model_path: Path, profile: Profile, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A 12000x12000 photo took 3.9 GB and 20 s: every pass copied it whole. The landmarks are normalised, so the
    photo read at MAX_SIDE_PX gives the same hand, in the original's coordinates and size."""
    from controller.perception import landmarker as module

    photo = _image(shared_data, "thumbs-up.png")  # 1920x1280
    monkeypatch.setattr(module, "MAX_SIDE_PX", 960)  # the rule at a size this test can afford
    with Landmarker(profile.perception, mode="image") as landmarker:
        read_sides: list[int] = []
        run_image = landmarker._run_image

        def recording_sides(rgb: np.ndarray) -> list[HandObservation]:
            read_sides.append(max(rgb.shape[:2]))
            return run_image(rgb)

        monkeypatch.setattr(landmarker, "_run_image", recording_sides)
        frame = landmarker.detect(photo, 0.0)
        smaller = cv2.resize(photo, (960, 640), interpolation=cv2.INTER_AREA)
        monkeypatch.undo()
        expected = landmarker.detect(smaller, 0.0)
    assert read_sides and max(read_sides) <= 960 * 1.2  # (a retry pads the image by its fraction)
    assert (frame.width_px, frame.height_px) == (1920, 1280)
    assert len(frame.hands) == len(expected.hands) == 1
    assert np.abs(frame.hands[0].image[:, :2] - expected.hands[0].image[:, :2]).max() < 1e-6
