"""The path recorder: gaps bridged or cut, outliers dropped, unusable paths refused clearly."""

from __future__ import annotations

import numpy as np
import pytest

from controller.errors import UsageError
from controller.messages import HandPose, frozen_array
from controller.perception.camera import CameraModel
from controller.profile import TrajectoryProfile
from controller.sim.synthetic_hand import SynthResult, shape_path, synthesize
from controller.sim.world_error import MEDIAPIPE_WORLD_ERROR
from controller.trajectory.diagnostics import truth_errors
from controller.trajectory.handpose import estimate_hand_pose
from controller.trajectory.palm_shape import OpenHandEstimator
from controller.trajectory.path import PathRecorder

PROFILE = TrajectoryProfile()
CAMERA = CameraModel.from_fov(640, 480, 60.0)
FACING = frozen_array(np.diag([1.0, -1.0, -1.0]))


def _recorder(t_s: np.ndarray, points: np.ndarray) -> PathRecorder:
    recorder = PathRecorder()
    for t, p in zip(t_s, points, strict=True):
        recorder.add(float(t), HandPose(float(t), frozen_array(p), FACING))
    return recorder


def _circle(t_s: np.ndarray) -> np.ndarray:
    return np.column_stack([0.1 * np.cos(t_s), 0.1 * np.sin(t_s), 0.6 + 0.02 * np.sin(2 * t_s)])


def test_that_short_gaps_are_bridged_keeping_every_sample_time() -> None:
    t_s = np.arange(90) / 30.0
    keep = np.ones(90, dtype=bool)
    keep[40:48] = False  # 0.3 s without the hand
    trajectory = _recorder(t_s[keep], _circle(t_s[keep])).finish(PROFILE)
    assert np.array_equal(trajectory.t_s, t_s[keep])
    assert trajectory.normal is not None and trajectory.normal.shape == (keep.sum(), 3)


def test_that_a_long_gap_cuts_the_path_and_the_longest_piece_is_kept() -> None:
    t_s = np.concatenate([np.arange(10) / 30.0, 1.0 + np.arange(150) / 30.0])  # 0.3 s, 0.7 s lost, 5 s
    recorder = _recorder(t_s, _circle(t_s))
    trajectory = recorder.finish(PROFILE)
    assert trajectory.t_s[0] == pytest.approx(1.0) and len(trajectory.t_s) == 150
    assert recorder.notes == [
        "the hand was lost for 0.7 s at 0.3 s into the drawing (1 gap(s) over 0.5 s); kept the longest piece,"
        " 1.00-5.97 s of the drawing's 5.97 s"
    ]


def test_that_a_gap_that_leaves_a_fragment_of_the_drawing_is_refused_saying_where_the_hand_was_lost() -> None:
    """A 0.7 s loss 1.9 s into a 7 s drawing cut it to its longest piece, 62 %, and the flight flew that fragment,
    said nowhere (R2's F6). Now a cut keeping under 80 % of the drawing's time is refused. Test fails before."""
    t_s = np.concatenate([np.arange(60) / 30.0, 2.7 + np.arange(120) / 30.0])
    with pytest.raises(UsageError, match=r"the hand was lost for 0\.7 s at 2\.0 s into the drawing") as refused:
        _recorder(t_s, _circle(t_s)).finish(PROFILE)
    assert "the longest piece left, 2.70-6.67 s of the drawing's 6.67 s, is 60 % of the drawing" in str(refused.value)
    assert "draw it again" in str(refused.value.hint)


def test_that_a_gross_outlier_is_dropped_and_its_neighbours_kept() -> None:
    t_s = np.arange(90) / 30.0
    points = _circle(t_s) + np.random.default_rng(0).normal(0, 0.001, (90, 3))
    points[45] += np.array([0.0, 0.0, 0.15])
    trajectory = _recorder(t_s, points).finish(PROFILE)
    assert len(trajectory.t_s) == 89 and t_s[45] not in trajectory.t_s


def test_that_a_clean_fast_star_keeps_all_its_corners() -> None:
    corners = np.array([[0, -1], [0.59, 0.81], [-0.95, -0.31], [0.95, -0.31], [-0.59, 0.81], [0, -1]]) * 0.1
    t_s = np.arange(150) / 30.0
    u = np.linspace(0, 5, 150)
    xy = np.column_stack([np.interp(u, np.arange(6), corners[:, a]) for a in range(2)])
    points = np.column_stack([xy, np.full(150, 0.6)])
    assert len(_recorder(t_s, points).finish(PROFILE).t_s) == 150


def test_that_repeated_or_earlier_times_are_ignored() -> None:
    recorder = _recorder(np.array([0.0, 0.1, 0.1, 0.05]), _circle(np.array([0.0, 0.1, 0.2, 0.3])))
    assert len(recorder) == 2


@pytest.mark.parametrize(
    ("t_s", "scale", "message"),
    [
        (np.arange(10) / 30.0, 1.0, "too short: 10 samples"),
        (np.arange(20) / 60.0, 1.0, "too short: 0.32 s"),
        (np.arange(20) / 4.0, 1.0, "too sparse"),
        (np.arange(60) / 30.0, 0.1, "too small"),
    ],
)
def test_that_an_unusable_path_is_refused_saying_why(t_s: np.ndarray, scale: float, message: str) -> None:
    profile = TrajectoryProfile(max_gap_s=1.0)
    points = _circle(t_s) * np.array([scale, scale, 1.0])
    points[:, 2] = 0.6
    with pytest.raises(UsageError, match=message):
        _recorder(t_s, points).finish(profile)


def test_that_no_samples_is_refused() -> None:
    with pytest.raises(UsageError, match="no path"):
        PathRecorder().finish(PROFILE)


def _read_drawing(seed: int) -> tuple[PathRecorder, PathRecorder, SynthResult]:
    """A varied hand drawing a star, each frame read as the hand reader does (against the open hand known
    when it came); one recorder keeps the hands (solved again at the end), the other only the poses."""
    t_s, path_m = shape_path("star", duration_s=6.0, depth_m=0.6, size_m=0.25)
    result = synthesize(
        t_s, path_m, camera=CAMERA, noise_px=1.5, dropout=0.05, seed=seed, hand_variation=0.15,
        world_error=MEDIAPIPE_WORLD_ERROR,
    )  # fmt: skip
    known = OpenHandEstimator()
    again, as_read = PathRecorder(), PathRecorder()
    for frame in result.frames:
        if frame.hand is None:
            continue
        known.update(frame.hand, True)
        pose = estimate_hand_pose(frame.hand, CAMERA, frame.t_s, 1.0, known.object_for(frame.hand))
        if pose is not None:
            again.add(frame.t_s, pose, frame.hand)
            as_read.add(frame.t_s, pose)
    return again, as_read, result


def test_that_a_first_drawing_is_solved_again_against_the_hand_its_own_frames_teach() -> None:
    ratios = []
    for seed in (0, 1):
        again, as_read, result = _read_drawing(seed)
        errors = []
        for recorder in (again, as_read):
            raw = recorder.finish(PROFILE)
            errors.append(
                truth_errors(
                    np.asarray(raw.t_s), np.asarray(raw.position_m), result.truth_t_s, result.truth_m
                ).shape_rmse_m
            )
        assert errors[0] < 0.008, errors
        ratios.append(errors[0] / errors[1])
    # measured: the raw path's shape error 0.49 and 0.54 of the one read frame by frame (seeds 0, 1)
    assert float(np.mean(ratios)) < 0.7, ratios


def test_that_poses_without_their_rays_are_kept_as_recorded() -> None:
    _, _, result = _read_drawing(0)
    hand = next(frame.hand for frame in result.frames if frame.hand is not None)
    t_s = np.arange(90) / 30.0
    recorder = PathRecorder()
    for t, p in zip(t_s, _circle(t_s), strict=True):  # e.g. the seed's method: no rays to solve again
        recorder.add(float(t), HandPose(float(t), frozen_array(p), FACING), hand)
    trajectory = recorder.finish(PROFILE)
    assert np.array_equal(trajectory.position_m, _circle(t_s))
