"""Which frames draw: the classifier, else the header's declared poses, else every frame with a hand."""

from __future__ import annotations

import pytest

from controller.errors import UsageError
from controller.perception.camera import CameraModel
from controller.perception.recording import RecordingHeader
from controller.profile import TrajectoryProfile
from controller.sim.synthetic_hand import SynthResult, shape_path, synthesize
from controller.trajectory.pipeline import detect_test, trajectory_from_frames

CAMERA = CameraModel.from_fov(640, 480, 60.0)


def _full() -> tuple[RecordingHeader, SynthResult]:
    t_s, points = shape_path("circle", duration_s=3.0, size_m=0.2)
    result = synthesize(t_s, points, script="full", camera=CAMERA, seed=2)
    header = RecordingHeader(camera=CAMERA, extra={"pose_intervals": [list(p) for p in result.pose_intervals]})
    return header, result


def test_that_the_header_intervals_pick_the_open_palm_frames_only() -> None:
    header, result = _full()
    source, test = detect_test(header, "header")
    drawing = [f.t_s for f in result.frames if f.hand is not None and test(f, f.hand)]
    start, end = header.extra["pose_intervals"][0][1:]
    assert source == "header" and drawing and all(start <= t < end for t in drawing)


def test_that_without_any_declaration_every_hand_frame_draws() -> None:
    _, result = _full()
    source, test = detect_test(RecordingHeader(camera=CAMERA), "all")
    assert source == "all" and all(test(f, f.hand) for f in result.frames if f.hand is not None)


def test_that_asking_for_missing_header_intervals_is_a_usage_error() -> None:
    with pytest.raises(UsageError, match="declares no open_palm"):
        detect_test(RecordingHeader(camera=CAMERA), "header")


def test_that_the_full_script_gives_the_drawn_path_within_a_centimetre() -> None:
    header, result = _full()
    run = trajectory_from_frames(
        header, result.frames, TrajectoryProfile(), truth=(result.truth_t_s, result.truth_m), detect_source="header"
    )
    assert run.errors["smoothed"]["rmse_m"] < 0.01
    assert run.summary()["detect_frames"] == "header"
