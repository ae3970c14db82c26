"""PnP hand pose: exact on clean landmarks, scaled by the hand size, orientation from the palm."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controller.perception.camera import CameraModel
from controller.sim.synthetic_hand import SynthResult, shape_path, synthesize
from controller.trajectory.handpose import estimate_hand_pose
from controller.trajectory.seed_method import SeedPoseEstimator, _squash

CAMERA = CameraModel.from_fov(640, 480, 60.0)


def _frames(hand_scale: float = 1.0, handedness: str = "Right", noise_px: float = 0.0) -> SynthResult:
    t_s, points = shape_path("spiral", duration_s=2.0, depth_m=0.6, size_m=0.2)
    return synthesize(
        t_s, points, camera=CAMERA, hand_scale=hand_scale, handedness=handedness, noise_px=noise_px, seed=1
    )


@pytest.mark.parametrize("handedness", ["Right", "Left"])
def test_that_clean_landmarks_give_the_true_palm_centre(handedness: str) -> None:
    result = _frames(handedness=handedness)
    for frame, truth in zip(result.frames, result.truth_m, strict=True):
        assert frame.hand is not None
        pose = estimate_hand_pose(frame.hand, CAMERA, frame.t_s)
        assert pose is not None
        assert np.linalg.norm(pose.position_m - truth) < 1e-6
        assert pose.normal[2] < -0.9  # the palm faces the camera
        assert np.allclose(pose.rotation.T @ pose.rotation, np.eye(3), atol=1e-9)


def test_that_the_model_palm_stands_in_for_missing_world_landmarks() -> None:
    result = _frames()
    for frame, truth in list(zip(result.frames, result.truth_m, strict=True))[::10]:
        assert frame.hand is not None
        hand = dataclasses.replace(frame.hand, world_m=None)
        pose = estimate_hand_pose(hand, CAMERA, frame.t_s)
        assert pose is not None
        assert np.linalg.norm(pose.position_m - truth) < 1e-4
        assert pose.normal[2] < -0.9


def test_that_a_larger_hand_reads_nearer_unless_its_size_is_given() -> None:
    result = _frames(hand_scale=1.1)
    frame, truth = result.frames[0], result.truth_m[0]
    assert frame.hand is not None
    assumed = estimate_hand_pose(frame.hand, CAMERA, frame.t_s, hand_size_scale=1.0)
    told = estimate_hand_pose(frame.hand, CAMERA, frame.t_s, hand_size_scale=1.1)
    assert assumed is not None and told is not None
    assert np.allclose(assumed.position_m * 1.1, truth, atol=1e-6)
    assert np.linalg.norm(told.position_m - truth) < 1e-6


def test_that_scrambled_landmarks_give_no_pose() -> None:
    result = _frames()
    frame = result.frames[0]
    assert frame.hand is not None
    scrambled = dataclasses.replace(frame.hand, image=np.random.default_rng(0).uniform(0.2, 0.8, (21, 3)))
    assert estimate_hand_pose(scrambled, CAMERA, frame.t_s) is None


def test_that_the_seed_method_measures_depth_from_the_first_hand() -> None:
    near = shape_path("line", duration_s=2.0, depth_m=0.5, size_m=0.05)
    points = near[1].copy()
    points[:, 2] = np.linspace(0.5, 0.7, len(points))  # straight away from the camera
    result = synthesize(near[0], points, camera=CAMERA, seed=2)
    estimator = SeedPoseEstimator(CAMERA)
    depths = [estimator.estimate(f.hand, f.t_s).position_m[2] for f in result.frames if f.hand is not None]
    assert depths[0] == pytest.approx(0.0, abs=1e-3)  # the first hand is its own reference (up to its tilt)
    assert depths[-1] > depths[0] + 0.01  # farther away reads as positive depth
    first_hand = result.frames[0].hand
    assert first_hand is not None and estimator.estimate(first_hand, 0.0).method == "seed"


def test_that_the_seed_squash_cuts_the_excess_beyond_90_degrees_to_a_tenth() -> None:
    assert _squash(-10.0, 1.0) == pytest.approx(90.0 + (100.0 - 90.0) * 0.1)
    assert _squash(3.0, 1.0) == pytest.approx(-9.0)


def test_that_a_distorted_image_is_undistorted_before_pnp_and_the_pose_keeps_its_rays() -> None:
    import cv2

    from controller.hands.hand_model import model_palm_m
    from controller.messages import HandObservation
    from controller.trajectory.handpose import solve_palm_pose

    camera = dataclasses.replace(CAMERA, distortion=(-0.3, 0.1, 0.0, 0.0, 0.0))  # a wide lens's barrel
    result = _frames()
    frame, truth = result.frames[0], result.truth_m[0]
    assert frame.hand is not None
    undistorted = estimate_hand_pose(frame.hand, CAMERA, frame.t_s)
    assert undistorted is not None
    # The same hand seen through the distorting lens: its palm points projected with the distortion.
    palm_m = model_palm_m("Right") @ undistorted.rotation.T + undistorted.position_m
    rays = np.asarray(undistorted.rays)
    points_m = np.column_stack([rays, np.ones(21)]) * 0.6  # every landmark along its own ray
    points_m[[0, 1, 5, 9, 13, 17]] = palm_m
    pixels, _ = cv2.projectPoints(points_m, np.zeros(3), np.zeros(3), camera.matrix, np.array(camera.distortion))
    image = np.column_stack([pixels.reshape(-1, 2) / [camera.width_px, camera.height_px], np.zeros(21)])
    hand = HandObservation("Right", 0.9, image, None)
    pose = estimate_hand_pose(hand, camera, frame.t_s)
    assert pose is not None and np.linalg.norm(pose.position_m - truth) < 1e-5
    ignored = estimate_hand_pose(hand, CAMERA, frame.t_s)  # the lens not known: the palm is read elsewhere
    assert ignored is None or np.linalg.norm(ignored.position_m - truth) > 1e-3
    again = solve_palm_pose(np.asarray(pose.rays), model_palm_m("Right"), frame.t_s)
    assert again is not None and np.allclose(again.position_m, pose.position_m)


@pytest.mark.parametrize("span", [1e-4, 1e-6])
def test_that_a_hand_too_small_for_pnp_or_rays_not_finite_give_no_pose_not_an_error(span: float) -> None:
    """OpenCV's SQPnP asserts (cv2.error, -215) on rays spanning under ~1e-3 (a hand of a pixel): `handpilot
    trajectory` said "internal error" and a live feed ended on that one frame (R2's F4); NaN rays came from absurd
    distortion. Now either is no pose for that frame. Test fails before: cv2.error raised."""
    from controller.hands.hand_model import model_palm_m
    from controller.trajectory.handpose import solve_palm_pose

    rays = np.random.default_rng(0).random((21, 2)) * span + 0.1
    assert solve_palm_pose(rays, model_palm_m("Right"), 0.0) is None
    rays[3] = np.nan
    assert solve_palm_pose(rays, model_palm_m("Right"), 0.0) is None
