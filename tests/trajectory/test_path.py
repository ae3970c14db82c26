"""The path recorder: gaps bridged or cut, outliers dropped, unusable paths refused clearly."""

from __future__ import annotations

import numpy as np
import pytest

from controller.errors import UsageError
from controller.messages import HandPose, frozen_array
from controller.profile import TrajectoryProfile
from controller.trajectory.path import PathRecorder

PROFILE = TrajectoryProfile()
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
    t_s = np.concatenate([np.arange(30) / 30.0, 2.0 + np.arange(60) / 30.0])
    recorder = _recorder(t_s, _circle(t_s))
    trajectory = recorder.finish(PROFILE)
    assert trajectory.t_s[0] == pytest.approx(2.0) and len(trajectory.t_s) == 60
    assert any("lost" in note for note in recorder.notes)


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
