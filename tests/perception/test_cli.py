"""`handpilot landmarks` and `handpilot setup` as a user runs them."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from controller.cli import main


def test_that_landmarks_json_prints_one_object_per_image_in_the_documented_shape(
    shared_data: Path, model_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    image = shared_data / "images" / "mediapipe-samples" / "thumbs-up.png"
    folder = shared_data / "images" / "mediapipe-samples"
    assert main(["landmarks", str(image), str(folder), "--json"]) == 0
    lines = capsys.readouterr().out.splitlines()
    objects = [json.loads(line) for line in lines]
    assert len(objects) == 1 + 4
    first = objects[0]
    assert list(first) == ["source", "frame", "t_s", "width", "height", "hands"]
    assert (first["source"], first["frame"], first["width"], first["height"]) == (str(image), 0, 1920, 1280)
    (hand,) = first["hands"]
    assert hand["handedness"] == "Right" and 0.0 <= hand["score"] <= 1.0
    assert len(hand["image"]) == 21 and all(len(p) == 3 for p in hand["image"])
    assert len(hand["world_m"]) == 21 and all(len(p) == 3 for p in hand["world_m"])
    victory = next(o for o in objects if o["source"].endswith("hand_victory.jpg"))
    assert victory["hands"] == []  # MediaPipe's full model finds no hand in this close-up


def test_that_landmarks_on_a_video_prints_every_frame_with_container_times(
    shared_data: Path, model_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    video = shared_data / "video" / "selfie_palm_fist_wave_720x1280_hevc.mp4"
    assert main(["landmarks", str(video), "--json", "--max-frames", "6", "--filter"]) == 0
    objects = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [o["frame"] for o in objects] == list(range(6))
    assert [round(o["t_s"] * 30) for o in objects] == list(range(6))
    assert all(len(o["hands"]) == 1 for o in objects)


def test_that_landmarks_on_a_bad_input_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / "broken.mp4"
    broken.write_bytes(b"not a video" * 100)
    assert main(["landmarks", str(broken)]) == 2
    assert "cannot be decoded" in capsys.readouterr().err
    assert main(["landmarks", str(tmp_path / "none.png")]) == 2


def test_that_landmarks_with_a_corrupt_model_says_what_to_do(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "hand_landmarker.task"
    bad.write_bytes(b"\x00" * 1000)
    image = shared_data / "images" / "mediapipe-samples" / "thumbs-up.png"
    assert main(["landmarks", str(image), "--model", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "not a model bundle" in err and "hint:" in err


def test_that_setup_with_a_cached_model_is_quick_and_idempotent(
    model_path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    cache = tmp_path / "handpilot"
    cache.mkdir()
    shutil.copy(model_path, cache / "hand_landmarker.task")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    for _ in range(2):
        assert main(["setup"]) == 0
    assert capsys.readouterr().out.count(str(cache / "hand_landmarker.task")) == 2


def test_that_setup_refuses_a_missing_wheel(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["setup", "--wheel", str(tmp_path / "none.whl")]) == 2
    assert "no such wheel" in capsys.readouterr().err
