"""Real hands turned in 3-D (issue 17): MediaPipe's world landmarks of shared photos, seen from other sides.

A thumbs-up pitched away from the camera keeps its thumb held out in 3-D while the image lays it over
the fist; the recogniser reads the thumb from both (poses.thumb_cues). The fists stay fists. An OK seen
edge-on keeps its ring and its three raised fingers in 3-D (poses.ok_score); open palms do not become OKs.
"""

from __future__ import annotations

import csv
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest

from controller.gestures.geometry import (
    FOUR,
    RING,
    finger_extension,
    image_points_px,
    palm_width,
    read_fingers,
    thumb_3d,
    thumb_crossed,
)
from controller.gestures.poses import MIN_PALM_FRACTION, classify_hand, judged_fingers, pose_scores
from controller.gestures.synthetic_views import turned_view
from controller.messages import FloatArray, HandObservation, Pose, frozen_array
from controller.perception.landmarker import Landmarker
from controller.perception.model import bundle_problem, cached_model_path
from controller.profile import Profile
from controller.shared_data import SHARED_DATA, shared_data_missing

WIDTH_PX, HEIGHT_PX = 640, 480
YAWS_DEG = (-30.0, 0.0, 30.0)
WIDE_YAWS_DEG = (-60.0, -30.0, 30.0, 60.0)  # the OK tests' turns: further, and never face-on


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


def _poses(
    worlds: list[FloatArray], pitch_deg: float, roll_deg: float, yaws_deg: tuple[float, ...] = YAWS_DEG
) -> Counter[str]:
    """The poses read of each hand turned by each yaw, pitched and rolled as given, and mirrored."""
    return Counter(
        classify_hand(_seen(world, yaw, pitch_deg, roll_deg, mirrored), WIDTH_PX, HEIGHT_PX).pose.value
        for world in worlds
        for yaw in yaws_deg
        for mirrored in (False, True)
    )


@pytest.mark.parametrize(("roll_deg", "pose"), [(0.0, "thumbs_up"), (180.0, "thumbs_down")])
def test_that_a_real_thumbs_pose_pitched_away_from_the_camera_is_still_read(
    sample_thumbs: list[FloatArray], roll_deg: float, pose: str
) -> None:
    # Pitched 15 degrees (the image's thumb lies over the fist: the image-only reading named 4 of 12 fists).
    assert _poses(sample_thumbs, 15.0, roll_deg)[pose] == 12
    # Pitched 30 degrees (the thumb ~40 degrees from vertical in 3-D): the image-only reading named none;
    # the 3-D reading given its half say on each of "extended" and "held out" apart (a quarter on the thumb
    # being out of the fist) 6, the rest fists (poses.thumb_cues).
    assert _poses(sample_thumbs, 30.0, roll_deg)[pose] >= 10
    # Pitched 40 degrees the image sees the thumb free of the fingers but not standing out of the fist
    # beyond them: 0 of 12 before the 3-D held-out could raise the image's free thumb (10 now).
    assert _poses(sample_thumbs, 40.0, roll_deg)[pose] >= 8
    # Towards the camera the image already showed it.
    assert _poses(sample_thumbs, -30.0, roll_deg)[pose] == 12


def test_that_a_thumb_only_the_3d_reading_holds_out_names_no_thumbs_pose(sample_thumbs: list[FloatArray]) -> None:
    # A real thumbs-up's 3-D landmarks with an image whose thumb lies on the fist (its tip on the index's
    # knuckle; MediaPipe's 3-D reading of some fists draws their thumb held out so): no thumbs command.
    for world in sample_thumbs:
        for mirrored in (False, True):
            hand = _seen(world, 0.0, 0.0, 0.0, mirrored)
            image = np.array(hand.image)
            image[2:5] = image[1] + (image[5] - image[1]) * np.array([[0.4], [0.7], [1.0]])
            tucked = HandObservation(hand.handedness, 1.0, frozen_array(image), hand.world_m)
            estimate = classify_hand(tucked, WIDTH_PX, HEIGHT_PX)
            assert estimate.pose not in (Pose.THUMBS_UP, Pose.THUMBS_DOWN) or estimate.confidence < 0.6, estimate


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


@pytest.fixture(scope="module")
def webcam_worlds() -> dict[int, list[FloatArray]]:
    """MediaPipe's world landmarks of the first 12 webcam-fingers photos of the 1-, 2- and 5-hands (pointing, V, palms)."""
    folder = _shared("webcam-fingers")
    with (folder / "labels.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    return {
        n: _world_landmarks(
            [folder / row["filename"] for row in rows if row["class"].startswith(str(n))][:12], Profile()
        )
        for n in (1, 2, 5)
    }


def _side_on(worlds: list[FloatArray]) -> Counter[str]:
    """The hands seen side-on (yaw -60 and +60, either hand), as the recogniser names them."""
    return Counter(
        classify_hand(_seen(world, yaw, 0.0, 0.0, mirrored), WIDTH_PX, HEIGHT_PX).pose.value
        for world in worlds
        for yaw in (-60.0, 60.0)
        for mirrored in (False, True)
    )


def test_that_a_real_v_sign_seen_side_on_is_still_a_v_sign(webcam_worlds: dict[int, list[FloatArray]]) -> None:
    # Side-on, the image spreads the thumb resting on the curled fingers away from them: the image-only
    # thumb read it extended (26 of 48 named V, 2 three, 20 nothing). In 3-D it lies across the palm (34 now).
    named = _side_on(webcam_worlds[2])
    assert named["v_sign"] >= 30, named
    assert named["three"] == 0, named


def test_that_a_real_v_signs_curled_fingers_stay_curled_with_its_top_towards_the_camera(
    webcam_worlds: dict[int, list[FloatArray]],
) -> None:
    # Pitched -30 degrees, the curled ring and little fingers fold along the line of sight and the image draws
    # them half straight: 60 of 96 views named V (34 none). In 3-D their tips fall short of a relaxed finger's (76 now).
    yaws = (-60.0, -30.0, 30.0, 60.0)
    assert _poses(webcam_worlds[2], -30.0, 0.0, yaws)["v_sign"] >= 72
    # No raised finger is taken for a curled one: the open palms keep all four, from the same views.
    assert _poses(webcam_worlds[5], -30.0, 0.0, yaws)["open_palm"] == 96


def test_that_a_real_pointing_hands_bent_middle_finger_drawn_straight_is_no_v_sign(
    webcam_worlds: dict[int, list[FloatArray]],
) -> None:
    # Pitched 30 degrees either way, the image draws some pointing hands' bent middle finger straight: 6 of 192
    # views named V (4 with only curled and packed fingers lowered). In 3-D its tip reaches no further than a
    # relaxed finger's.
    yaws = (-60.0, -30.0, 30.0, 60.0)
    named = _poses(webcam_worlds[1], -30.0, 0.0, yaws) + _poses(webcam_worlds[1], 30.0, 0.0, yaws)
    assert named["v_sign"] == 0, named
    assert sum(n for pose, n in named.items() if pose.startswith("point_")) >= 184, named


# The pitched V whose ring finger the image reads most extended: its 3-D reading has it curled and packed; the V
# sign whose thumb the image reads most extended side-on: its 3-D reading has it across the palm.
@pytest.mark.parametrize(
    ("finger", "landmarks", "yaws_deg", "pitch_deg", "shift_m"),
    [("ring", slice(RING[0], RING[3] + 1), (-60.0, -30.0, 30.0, 60.0), -30.0, 0.12),
     ("thumb", slice(1, 5), (-60.0, 60.0), 0.0, 0.08)],
    ids=["ring", "thumb"],
)  # fmt: skip
def test_that_a_3d_finger_the_image_does_not_show_is_not_used(
    webcam_worlds: dict[int, list[FloatArray]],
    finger: str,
    landmarks: slice,
    yaws_deg: tuple[float, ...],
    pitch_deg: float,
    shift_m: float,
) -> None:
    hand = max(
        (_seen(world, yaw, pitch_deg, 0.0, False) for world in webcam_worlds[2] for yaw in yaws_deg),
        key=lambda seen: getattr(read_fingers(image_points_px(seen, WIDTH_PX, HEIGHT_PX)), finger),
    )
    image_px = image_points_px(hand, WIDTH_PX, HEIGHT_PX)
    reading = read_fingers(image_px)
    assert getattr(reading, finger) > 0.5
    assert getattr(judged_fingers(image_px, reading, np.asarray(hand.world_m)), finger) < 0.5
    # The same image with 3-D landmarks whose finger lies elsewhere (another guess than the image's): the image stands.
    elsewhere = np.array(hand.world_m)
    elsewhere[landmarks] += np.array([0.0, shift_m, 0.0])
    assert getattr(judged_fingers(image_px, reading, elsewhere), finger) == pytest.approx(
        getattr(reading, finger), abs=0.01
    )


def test_that_a_thumb_across_the_palm_is_told_from_an_extended_one_from_any_side(
    webcam_worlds: dict[int, list[FloatArray]],
) -> None:
    for n, crossed in ((2, True), (5, False)):
        for world in webcam_worlds[n]:
            for yaw, pitch, roll in ((0.0, 0.0, 0.0), (60.0, 0.0, 0.0), (-60.0, 30.0, 30.0)):
                _, turned = turned_view(world, yaw, pitch_deg=pitch, roll_deg=roll)
                assert (thumb_crossed(turned) > 0.5) == crossed, (n, yaw, pitch, roll)
    # The open palms keep all five fingers side-on: the thumb held out is not taken for one across the palm.
    assert _side_on(webcam_worlds[5])["open_palm"] >= 44


# Webcam-fingers photos of the OK sign (by eye: the thumb's tip meets the curled index's in a ring), the
# ones MediaPipe draws with a ring.
OK_PHOTOS = (
    "1528664299.56_pic00058", "1528664299.56_pic00060", "1528664299.56_pic00150", "2_pic00219", "2_pic00222",
    "2_pic00223", "2_pic00235", "2_pic00238", "3_1528505750.77_pic00023", "3_1528505750.77_pic00034",
    "3_pic00024", "996_pic00052",
)  # fmt: skip


@pytest.fixture(scope="module")
def ok_worlds() -> list[FloatArray]:
    folder = _shared("webcam-fingers")
    worlds = _world_landmarks([folder / f"{name}.jpg" for name in OK_PHOTOS], Profile())
    assert len(worlds) == len(OK_PHOTOS)
    return worlds


def test_that_a_real_ok_sign_seen_edge_on_is_still_ok(ok_worlds: list[FloatArray]) -> None:
    # Side-on the image draws the middle, ring and little fingers behind each other (half extended):
    # the image alone named 30 of 48 OK, and 18 of 48 pitched 30 degrees away. In 3-D they stay raised.
    assert _side_on(ok_worlds)["ok"] >= 46
    pitched = Counter(
        classify_hand(_seen(world, yaw, -30.0, 0.0, mirrored), WIDTH_PX, HEIGHT_PX).pose.value
        for world in ok_worlds
        for yaw in (-60.0, 60.0)
        for mirrored in (False, True)
    )
    assert pitched["ok"] >= 36, pitched


EDGE_ON_YAWS_DEG = (-90.0, 90.0)  # the palm seen exactly edge-on: the OK held in profile to the camera


def test_that_a_real_ok_sign_seen_exactly_edge_on_is_read_from_3d(ok_worlds: list[FloatArray]) -> None:
    # Exactly edge-on the palm's width all but vanishes in the image (MIN_PALM_FRACTION), which cannot
    # read the fingers: the recogniser said none (362 of 432 OK, 70 none). In 3-D the ring and raised fingers stay.
    named = Counter[str]()
    for pitch_deg in (-30.0, 0.0, 30.0):
        for roll_deg in (-30.0, 0.0, 30.0):
            named += _poses(ok_worlds, pitch_deg, roll_deg, EDGE_ON_YAWS_DEG)
    assert named["ok"] >= 420, named


def test_that_real_open_palms_and_v_signs_seen_exactly_edge_on_are_no_ok(
    webcam_worlds: dict[int, list[FloatArray]],
) -> None:
    # Only the OK is read from 3-D where the image cannot read the palm: an edge-on palm or V names no OK.
    named = Counter[str]()
    for pitch_deg in (-30.0, 0.0, 30.0):
        for roll_deg in (-30.0, 0.0, 30.0):
            named += _poses(webcam_worlds[5] + webcam_worlds[2], pitch_deg, roll_deg, EDGE_ON_YAWS_DEG)
    assert named["ok"] == 0, named


def _edge_on(world: FloatArray, side_deg: float, pitch_deg: float, mirrored: bool) -> HandObservation:
    """The hand pitched, then turned about the vertical axis to where the image draws its palm narrowest (+-90 +- 30 degrees)."""
    views = (_seen(world, side_deg + offset, pitch_deg, 0.0, mirrored) for offset in np.arange(-30.0, 30.5, 0.5))
    return min(views, key=lambda seen: palm_width(image_points_px(seen, WIDTH_PX, HEIGHT_PX)))


def _palm_unseen(view: HandObservation) -> bool:
    """Whether the image draws the palm narrower than ``MIN_PALM_FRACTION`` of the hand (the recogniser's edge-on guard)."""
    image_px = image_points_px(view, WIDTH_PX, HEIGHT_PX)
    return palm_width(image_px) < MIN_PALM_FRACTION * float(np.ptp(image_px, axis=0).max())


def test_that_a_real_open_palm_seen_exactly_edge_on_is_read_from_3d(webcam_worlds: dict[int, list[FloatArray]]) -> None:
    # Turned until its palm's width all but vanishes (MIN_PALM_FRACTION), the image cannot read the fingers
    # and the recogniser said none. In 3-D the four fingers stay straight and reach out as a palm's; the V
    # signs (two fingers curled) stay no open palm.
    named: dict[int, Counter[str]] = {}
    for n in (5, 2):
        views = [
            _edge_on(world, side, pitch, mirrored)
            for world in webcam_worlds[n]
            for side in (-90.0, 90.0)
            for pitch in (-30.0, 0.0, 30.0)
            for mirrored in (False, True)
        ]
        views = [view for view in views if _palm_unseen(view)]  # some palms keep a width, turned about one axis
        named[n] = Counter(classify_hand(view, WIDTH_PX, HEIGHT_PX).pose.value for view in views)
    # 20 palm and 18 V views meet the guard: 8 palms named (none before; the others' 3-D fingers fall short), no V.
    assert named[5]["open_palm"] >= 8, named
    assert named[2]["open_palm"] == 0, named


def test_that_real_open_palms_turned_any_way_are_no_ok(webcam_worlds: dict[int, list[FloatArray]]) -> None:
    # Edge-on the image may lay the thumb tip over the index's; in 3-D they are a palm size apart.
    named: Counter[str] = Counter()
    for pitch_deg in (-30.0, 0.0, 30.0):
        for roll_deg in (-30.0, 30.0):
            named += _poses(webcam_worlds[5], pitch_deg, roll_deg) + _side_on(webcam_worlds[5])
    assert named["ok"] == 0, named


def test_that_an_ok_read_from_3d_landmarks_the_image_does_not_show_is_not_used(ok_worlds: list[FloatArray]) -> None:
    # The side-on OK whose fingers the image reads least extended: named OK from its 3-D reading.
    hand = min(
        (_seen(world, yaw, 0.0, 0.0, False) for world in ok_worlds for yaw in (-60.0, 60.0)),
        key=lambda seen: read_fingers(image_points_px(seen, WIDTH_PX, HEIGHT_PX)).pinky,
    )
    image_px = image_points_px(hand, WIDTH_PX, HEIGHT_PX)
    reading = read_fingers(image_px)
    world = np.asarray(hand.world_m)
    assert pose_scores(image_px, reading)[Pose.OK] < 0.5  # the image alone: no OK
    assert pose_scores(image_px, reading, world)[Pose.OK] >= 0.5
    # The same image with 3-D landmarks whose little finger lies elsewhere (another guess than the image's): the image stands.
    elsewhere = np.array(world)
    elsewhere[17:21] += np.array([0.0, 0.08, 0.0])
    # (to 1e-4: the curled 3-D index's reach still weighs, by ~1e-6, against an index reaching out as a palm's)
    assert pose_scores(image_px, reading, elsewhere)[Pose.OK] == pytest.approx(
        pose_scores(image_px, reading)[Pose.OK], abs=1e-4
    )


def test_that_a_real_ok_closed_by_the_thumbs_pad_is_ok_from_any_side() -> None:
    # Two webcam-fingers OKs whose thumb presses on the index's nail from in front: MediaPipe draws the
    # thumb tip beyond the index, 0.67-0.83 palm sizes from its tip in 3-D, while the thumb's pad lies on
    # the index's end (0.12-0.23). Read by the thumb tip alone, 14 of their 48 turned views were OK.
    folder = _shared("webcam-fingers")
    worlds = _world_landmarks([folder / "3_pic00013.jpg", folder / "3_pic00010.jpg"], Profile())
    assert len(worlds) == 2
    named = sum((_poses(worlds, pitch_deg, 0.0, WIDE_YAWS_DEG) for pitch_deg in (-30.0, 0.0, 30.0)), Counter[str]())
    assert named["ok"] >= 28, named


def test_that_a_real_ok_whose_3d_index_is_curled_closes_its_ring_on_the_phalanges() -> None:
    # MediaPipe's world landmarks draw the fingers' phalanges in other proportions than the image: these
    # OKs' curled index reads 0.4 extended by its 3-D chain, which halved the ring's touch on its last
    # phalanges. Its tip short of its knuckle (``Packing``'s reach, 0.5 palm sizes) says it is curled.
    folder = _shared("webcam-fingers")
    names = ("2_pic00256", "2_pic00257", "3_pic00010")
    worlds = _world_landmarks([folder / f"{name}.jpg" for name in names], Profile())
    assert len(worlds) == len(names)
    named = sum((_poses(worlds, pitch_deg, 0.0, WIDE_YAWS_DEG) for pitch_deg in (-30.0, 0.0, 30.0)), Counter[str]())
    assert named["ok"] >= 66, named


def test_that_the_3d_fingers_of_a_real_ok_are_read_without_the_projections_proportion_cue() -> None:
    # MediaPipe's world landmarks draw the raised fingers' outer phalanges long (these two OKs' ring
    # fingers: log ratio 0.76-0.80, the image's ~0.2), and the proportion cue, which looks for a curled
    # finger a projection makes look straight, read them 0.62-0.70 extended: the OK's 3-D reading, the
    # product of three such fingers, fell under 0.5 (60 of 96 turned views OK). In 3-D a straight chain
    # is a straight finger; the curled fingers of real fists still read curled.
    folder = _shared("webcam-fingers")
    worlds = _world_landmarks(
        [folder / "3_1528499009.07_pic00039.jpg", folder / "3_1528505750.77_pic00023.jpg"], Profile()
    )
    assert len(worlds) == 2
    for world in worlds:
        assert finger_extension(world, RING) < 0.75
        assert finger_extension(world, RING, projected=False) > 0.9
    named = sum(
        (_poses(worlds, pitch, roll, WIDE_YAWS_DEG) for pitch in (-30.0, 0.0, 30.0) for roll in (-30.0, 30.0)),
        Counter[str](),
    )
    assert named["ok"] >= 90, named
    with (folder / "labels.csv").open(newline="") as handle:
        fists = [folder / row["filename"] for row in csv.DictReader(handle) if row["class"].startswith("0")]
    for world in _world_landmarks(fists[:12], Profile()):
        assert max(finger_extension(world, chain, projected=False) for chain in FOUR) < 0.5
