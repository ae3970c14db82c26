"""The synthetic hand: exact replay, faithful faults, a scripted interaction a recogniser can read."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.errors import UsageError
from controller.hands.hand_model import OK_SIGN, OPEN_PALM, PALM_CENTRE_INDICES, hand_landmarks_m
from controller.messages import HandFrame
from controller.perception.camera import CameraModel
from controller.perception.recording import frame_to_json, load_recording
from controller.sim.path_csv import load_path_csv
from controller.sim.synthetic_hand import SHAPES, SynthOptions, shape_path, synth_to_files, synthesize, write_synthetic

CAMERA = CameraModel.from_fov(640, 480, 60.0)


def _as_json(frames: list[HandFrame]) -> list[dict[str, object]]:
    return [frame_to_json(frame) for frame in frames]


def _circle(duration_s: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    return shape_path("circle", duration_s=duration_s, depth_m=0.6, size_m=0.2)


def test_that_the_model_hand_is_centred_on_its_palm_centre_in_every_shape() -> None:
    for shape in (OPEN_PALM, OK_SIGN):
        points = hand_landmarks_m(shape)
        assert np.allclose(points[list(PALM_CENTRE_INDICES)].mean(axis=0), 0.0, atol=1e-12)
    ok = hand_landmarks_m(OK_SIGN)
    assert np.linalg.norm(ok[4] - ok[8]) < 0.012  # thumb tip touches index tip


def test_that_a_left_hand_is_the_mirror_image_of_a_right_hand() -> None:
    right = hand_landmarks_m(OPEN_PALM, handedness="Right")
    left = hand_landmarks_m(OPEN_PALM, handedness="Left")
    assert np.allclose(left[:, 0], -right[:, 0]) and np.allclose(left[:, 1:], right[:, 1:])


@pytest.mark.parametrize("shape", SHAPES)
def test_that_each_shape_is_centred_at_its_depth_and_about_its_size(shape: str) -> None:
    t_s, points = shape_path(shape, duration_s=4.0, depth_m=0.7, size_m=0.2)
    assert t_s[0] == 0.0 and t_s[-1] == pytest.approx(4.0) and np.all(np.diff(t_s) > 0)
    extent = np.ptp(points[:, :2], axis=0).max()
    assert 0.1 < extent <= 0.2 + 1e-9
    assert abs(points[:, 2].mean() - 0.7) < 0.1


def test_that_the_truth_is_the_path_at_every_frame_time() -> None:
    t_s, points = _circle()
    result = synthesize(t_s, points, camera=CAMERA, fps=30.0)
    assert len(result.truth_t_s) == len(result.frames)
    assert np.allclose(result.truth_t_s, [f.t_s for f in result.frames])
    expected = np.column_stack([np.interp(result.truth_t_s, t_s, points[:, a]) for a in range(3)])
    assert np.abs(result.truth_m - expected).max() < 2e-3  # pchip vs linear interpolation of a dense path


def test_that_the_same_seed_replays_exactly_and_another_seed_differs() -> None:
    t_s, points = _circle()

    def run(seed: int) -> list[HandFrame]:
        return synthesize(t_s, points, camera=CAMERA, noise_px=1.5, dropout=0.1, outliers=0.05, seed=seed).frames

    first, again, other = run(7), run(7), run(8)
    assert _as_json(first) == _as_json(again)
    assert _as_json(first) != _as_json(other)


def test_that_dropouts_miss_about_the_asked_share_of_frames() -> None:
    t_s, points = _circle(duration_s=10.0)
    result = synthesize(t_s, points, camera=CAMERA, dropout=0.2, seed=1)
    missed = sum(1 for frame in result.frames if not frame.hands) / len(result.frames)
    assert 0.15 < missed < 0.25


def test_that_pixel_noise_has_the_asked_sigma() -> None:
    t_s, points = _circle()
    clean = synthesize(t_s, points, camera=CAMERA, seed=3)
    noisy = synthesize(t_s, points, camera=CAMERA, seed=3, noise_px=2.0)
    diffs = np.concatenate(
        [
            (n.hands[0].image[:, 0] - c.hands[0].image[:, 0]) * 640
            for c, n in zip(clean.frames, noisy.frames, strict=True)
        ]
    )
    assert diffs.std() == pytest.approx(2.0, rel=0.1)


def test_that_a_larger_hand_looks_larger_but_keeps_model_sized_world_landmarks() -> None:
    t_s, points = _circle()
    normal = synthesize(t_s, points, camera=CAMERA, seed=2)
    large = synthesize(t_s, points, camera=CAMERA, seed=2, hand_scale=1.2)
    a, b = normal.frames[0].hands[0], large.frames[0].hands[0]
    assert np.ptp(b.image[:, 1]) / np.ptp(a.image[:, 1]) == pytest.approx(1.2, rel=0.01)
    assert a.world_m is not None and b.world_m is not None
    assert np.allclose(a.world_m, b.world_m)


def test_that_the_full_script_runs_its_phases_in_order_and_declares_the_poses() -> None:
    t_s, points = _circle()
    result = synthesize(t_s, points, script="full", camera=CAMERA)
    names = [name for name, _, _ in result.phases]
    assert names[0] == "enter" and "draw" in names and names.count("ok") == 1 and "ok_confirm" in names
    assert all(a[2] == pytest.approx(b[1]) for a, b in zip(result.phases, result.phases[1:], strict=False))
    draw = next(p for p in result.phases if p[0] == "draw")
    assert draw[2] - draw[1] == pytest.approx(t_s[-1] - t_s[0])
    poses = [pose for pose, _, _ in result.pose_intervals]
    assert poses == ["open_palm", "ok", "ok"]
    assert not result.frames[-1].hands  # the hand has been lowered out of the image


def test_that_the_gesture_recogniser_reads_the_scripted_poses() -> None:
    poses_module = pytest.importorskip("controller.gestures.poses")
    t_s, points = _circle()
    result = synthesize(t_s, points, script="full", camera=CAMERA, noise_px=1.5, seed=4)
    seen: dict[str, Counter[str]] = {}
    for frame in result.frames:
        if frame.hand is None:
            continue
        phase = next(name for name, start, end in result.phases if start <= frame.t_s < end + 1e-9)
        pose = poses_module.classify_hand(frame.hand, frame.width_px, frame.height_px).pose.value
        seen.setdefault(phase, Counter())[pose] += 1
    for phase, pose in (("palm_hold", "open_palm"), ("draw", "open_palm"), ("ok", "ok"), ("ok_confirm", "ok")):
        counts = seen[phase]
        assert counts[pose] >= 0.9 * sum(counts.values()), (phase, counts)
    assert seen["relax"]["open_palm"] == 0, seen["relax"]  # an open palm here would restart the capture


def test_that_a_written_recording_replays_with_its_truth(tmp_path: Path) -> None:
    t_s, points = _circle()
    result = synthesize(t_s, points, script="full", camera=CAMERA, noise_px=1.0, seed=5)
    written = write_synthetic(result, tmp_path / "rec", tmp_path / "TRUTH.csv", CAMERA, settings={"shape": "circle"})
    header, frames = load_recording(written)
    assert _as_json(frames) == _as_json(result.frames)
    assert header.extra["phases"][0][0] == "enter"
    assert header.extra["pose_intervals"][0][0] == "open_palm"
    truth_t, truth_m = load_path_csv(tmp_path / "TRUTH.csv")
    assert np.array_equal(truth_t, result.truth_t_s) and np.array_equal(truth_m, result.truth_m)


def test_that_synth_to_files_is_byte_for_byte_repeatable(tmp_path: Path) -> None:
    options = SynthOptions(shape="line", noise_px=1.5, dropout=0.05, seed=9, duration_s=2.0)
    synth_to_files(options, tmp_path / "a.jsonl", tmp_path / "a.csv")
    synth_to_files(options, tmp_path / "b.jsonl", tmp_path / "b.csv")
    assert (tmp_path / "a.jsonl").read_text().splitlines()[1:] == (tmp_path / "b.jsonl").read_text().splitlines()[1:]
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


@pytest.mark.parametrize(
    "kwargs",
    [{"dropout": 1.0}, {"outliers": -0.1}, {"hand_scale": 0.0}, {"noise_px": -1.0}],
)
def test_that_bad_settings_are_refused_with_a_usage_error(kwargs: dict[str, Any]) -> None:  # one setting each
    t_s, points = _circle()
    with pytest.raises(UsageError):
        synthesize(t_s, points, camera=CAMERA, **kwargs)


def test_that_a_path_behind_the_camera_is_refused() -> None:
    t_s, points = _circle()
    with pytest.raises(UsageError, match="in front of the camera"):
        synthesize(t_s, points - np.array([0.0, 0.0, 0.6]), camera=CAMERA)


def test_that_an_unknown_shape_is_refused() -> None:
    with pytest.raises(UsageError, match="unknown shape"):
        shape_path("hexagon")
