"""Frame sources: spec parsing, container timestamps (H.264 and HEVC), stills, and failing devices."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from controller.perception.sources import (
    CapturedFrame,
    ImageSource,
    SourceError,
    SourceSpec,
    VideoFileSource,
    WebcamSource,
    parse_source,
)


def test_that_source_specs_are_parsed_by_prefix_or_by_what_the_path_is(tmp_path: Path) -> None:
    (tmp_path / "shots").mkdir()
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "recording.jsonl").write_text("{}\n")
    assert parse_source("webcam:0") == SourceSpec("webcam", "0")
    assert parse_source("video:/x/y.bin") == SourceSpec("video", "/x/y.bin")
    assert parse_source("replay:/x/r.jsonl") == SourceSpec("replay", "/x/r.jsonl")
    assert parse_source("tello") == SourceSpec("tello", "11111")
    assert parse_source("tello:5000") == SourceSpec("tello", "5000")
    assert parse_source("clip.MP4").kind == "video"
    assert parse_source("hand.png").kind == "images"
    assert parse_source("run.jsonl").kind == "replay"
    assert parse_source(str(tmp_path / "shots")).kind == "images"
    assert parse_source(str(tmp_path / "rec")).kind == "replay"


@pytest.mark.parametrize("spec", ["webcam:front", "webcam:", "video:", "/no/such/file", "tello:x", "tello:70000"])
def test_that_bad_specs_are_refused_clearly(spec: str) -> None:
    with pytest.raises(SourceError):
        parse_source(spec)


@pytest.mark.parametrize(
    ("name", "frames", "fps"),
    [("open_hand_moving_640x360.mp4", 202, 25.0), ("selfie_palm_fist_wave_720x1280_hevc.mp4", 180, 30.0)],
)
def test_that_videos_are_stamped_by_their_container(shared_data: Path, name: str, frames: int, fps: float) -> None:
    with VideoFileSource(shared_data / "video" / name) as source:
        stamps = [(f.index, f.t_s, f.image_bgr.shape) for f in source]
    assert len(stamps) == frames
    times = np.array([t for _, t, _ in stamps])
    assert times[0] == 0.0
    assert np.allclose(np.diff(times), 1.0 / fps, atol=1e-6)
    assert [i for i, _, _ in stamps] == list(range(frames))


def test_that_a_missing_or_undecodable_video_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="no such video"):
        VideoFileSource(tmp_path / "none.mp4")
    garbage = tmp_path / "broken.mp4"
    garbage.write_bytes(b"\x00\x01not a video" * 200)
    with pytest.raises(SourceError, match="cannot be decoded"):
        VideoFileSource(garbage)


def test_that_a_folder_of_images_plays_in_name_order_and_a_bad_image_is_named(tmp_path: Path) -> None:
    for name in ("b.png", "a.png"):
        cv2.imwrite(str(tmp_path / name), np.zeros((8, 8, 3), dtype=np.uint8))
    (tmp_path / "notes.txt").write_text("not an image")
    frames = list(ImageSource(tmp_path, fps=10.0))
    assert [Path(f.source).name for f in frames] == ["a.png", "b.png"]
    assert [f.t_s for f in frames] == [0.0, 0.1]
    (tmp_path / "c.png").write_bytes(b"truncated")
    with pytest.raises(SourceError, match=r"c\.png"):
        list(ImageSource(tmp_path))


class _UnpluggedCamera:
    """Behaves like cv2.VideoCapture on a camera pulled out after ``good_frames`` frames."""

    def __init__(self, good_frames: int) -> None:
        self.good_frames = good_frames
        self.released = False

    def isOpened(self) -> bool:  # OpenCV's name
        return True

    def set(self, prop: int, value: float) -> bool:
        return True

    def get(self, prop: int) -> float:
        return 30.0 if prop == cv2.CAP_PROP_FPS else 0.0

    def read(self) -> tuple[bool, Any]:
        if self.good_frames > 0:
            self.good_frames -= 1
            return True, np.zeros((4, 4, 3), dtype=np.uint8)
        return False, None

    def release(self) -> None:
        self.released = True


def test_that_an_unplugged_webcam_ends_with_a_clear_error() -> None:
    camera = _UnpluggedCamera(good_frames=3)
    clock = iter([1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0])
    source = WebcamSource(0, now_s=lambda: next(clock), capture_factory=lambda index: camera)
    received: list[CapturedFrame] = []
    with pytest.raises(SourceError, match="stopped delivering"):
        received.extend(source)
    assert [f.t_s for f in received] == [1.0, 1.5, 2.0]
    source.close()
    assert camera.released


def test_that_a_photo_saved_without_its_suffix_is_read_as_a_still(tmp_path: Path) -> None:
    """It was read as a one-frame video: the video-mode landmarker, no mirror ensemble, none of classify's rereads."""
    photo = tmp_path / "photo"  # e.g. saved from a browser without its .jpg
    assert cv2.imwrite(str(tmp_path / "photo.png"), np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "photo.png").rename(photo)
    assert parse_source(str(photo)) == SourceSpec("images", str(photo))
    notes = tmp_path / "notes.txt"
    notes.write_text("not a picture\n", encoding="utf-8")
    assert parse_source(str(notes)) == SourceSpec("video", str(notes))  # the decoder judges it, and says so
    assert parse_source(str(tmp_path / "wave.gif")) == SourceSpec("video", str(tmp_path / "wave.gif"))  # a clip


def test_that_an_mjpeg_stream_is_a_video_and_a_fifo_is_not_read_to_judge_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A raw MJPEG stream starts with a JPEG's header: it was read as one still (1 frame of 20). A FIFO with no
    writer would hang the header's read."""
    import os

    import controller.perception.sources as sources

    frames = [cv2.imencode(".jpg", np.full((16, 16, 3), 40 * i, np.uint8))[1].tobytes() for i in range(3)]
    for name in ("cam.mjpeg", "cam.MJPG"):
        (tmp_path / name).write_bytes(b"".join(frames))
        assert parse_source(str(tmp_path / name)) == SourceSpec("video", str(tmp_path / name))
    with VideoFileSource(tmp_path / "cam.mjpeg") as source:
        assert len(list(source)) == 3
    fifo = tmp_path / "camera"
    os.mkfifo(fifo)

    def opened(path: object) -> bool:
        raise AssertionError(f"{path} was opened to read its header")

    monkeypatch.setattr(sources, "image_format_known", opened)
    assert parse_source(str(fifo)) == SourceSpec("video", str(fifo))
