"""Landmarks for files and cameras frame by frame, as fast as they come: no pacing, nothing dropped.

What ``handpilot landmarks`` prints and what the tests and benchmarks measure. Stills run in
MediaPipe's IMAGE mode (each image on its own); videos and webcams in VIDEO mode (tracking from
frame to frame), with a fresh landmarker per video so timestamps start again.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from typing import Any

from controller.messages import HandFrame, HandObservation
from controller.perception.filter import LandmarkFilter
from controller.perception.landmarker import Landmarker
from controller.perception.recording import frame_to_json, iter_frames
from controller.perception.rereads import reread
from controller.perception.sources import CapturedFrame, FrameSource, open_source, parse_source
from controller.profile import Profile
from controller.report.progress import with_progress


def frame_json(frame: HandFrame) -> dict[str, Any]:
    """The ``landmarks --json`` object for one frame: the recording's frame line led by its source."""
    line = frame_to_json(frame)
    return {"source": frame.source, "frame": line.pop("frame"), "t_s": line.pop("t_s"), **line}


def _read_frames(
    source: FrameSource, landmarker: Landmarker, max_frames: int | None, progress: bool
) -> Iterator[tuple[CapturedFrame, HandFrame]]:
    """Each captured frame of ``source`` with what the landmarker found in it (``progress`` on a terminal)."""
    frames: Iterable[CapturedFrame] = source
    if progress:
        expected = source.expected_frames
        total = expected if max_frames is None or expected is None else min(expected, max_frames)
        frames = with_progress(source, total, source.name)
    for count, captured in enumerate(frames):
        if max_frames is not None and count >= max_frames:
            return
        yield captured, landmarker.detect(captured.image_bgr, captured.t_s, captured.index, captured.source)


def _frames_of(
    source: FrameSource, landmarker: Landmarker, max_frames: int | None, progress: bool
) -> Iterator[HandFrame]:
    for _, frame in _read_frames(source, landmarker, max_frames, progress):
        yield frame


# Per hand of a still: its reading in the ``wide`` view (None where the view lost it); None for a frame that is no still.
Rereads = tuple[HandObservation | None, ...] | None


def landmark_frames_reread(
    inputs: Sequence[str],
    profile: Profile,
    model_path: str | None = None,
    progress: bool = False,
) -> Iterator[tuple[HandFrame, Rereads]]:
    """``landmark_frames`` with every hand of a still image read again in the ``wide`` view (perception/rereads.py).

    Frames of videos, webcams and recordings come with None: only stills are read more than once.
    """
    specs = [parse_source(text) for text in inputs]  # every spec checked before any work starts
    landmarker: Landmarker | None = None
    camera = profile.camera
    try:
        for spec, text in zip(specs, inputs, strict=True):
            if spec.kind != "images":
                for frame in landmark_frames([text], profile, model_path, progress=progress):
                    yield frame, None
                continue
            if landmarker is None:
                landmarker = Landmarker(profile.perception, mode="image", model_path=model_path)
            with open_source(spec, fps=camera.fps, width_px=camera.width_px, height_px=camera.height_px) as source:
                for captured, frame in _read_frames(source, landmarker, None, progress):
                    yield frame, tuple(reread(landmarker, captured.image_bgr, h) for h in frame.hands)
    finally:
        if landmarker is not None:
            landmarker.close()


def landmark_frames(
    inputs: Sequence[str],
    profile: Profile,
    model_path: str | None = None,
    filtered: bool = False,
    max_frames: int | None = None,
    progress: bool = False,
) -> Iterator[HandFrame]:
    """HandFrames for every image, video frame or webcam frame of ``inputs`` in order.

    ``filtered`` runs the profile's landmark filter over each video (not over stills, which are
    unrelated images); ``max_frames`` caps each input (a webcam otherwise runs until interrupted).
    A recording (``replay:PATH`` or ``.jsonl``) yields its recorded frames. ``progress`` shows how
    far through each image folder or video the work is, on a terminal (controller.report.progress).
    """
    specs = [parse_source(text) for text in inputs]  # every spec checked before any work starts
    image_landmarker: Landmarker | None = None
    camera = profile.camera
    try:
        for spec in specs:
            if spec.kind == "replay":
                for count, frame in enumerate(iter_frames(spec.target)):
                    if max_frames is not None and count >= max_frames:
                        break
                    yield frame
                continue
            with open_source(spec, fps=camera.fps, width_px=camera.width_px, height_px=camera.height_px) as source:
                if spec.kind == "images":
                    if image_landmarker is None:
                        image_landmarker = Landmarker(profile.perception, mode="image", model_path=model_path)
                    yield from _frames_of(source, image_landmarker, max_frames, progress)
                    continue
                with Landmarker(profile.perception, mode="video", model_path=model_path) as landmarker:
                    landmark_filter = LandmarkFilter(profile.perception.filter) if filtered else None
                    for frame in _frames_of(source, landmarker, max_frames, progress):
                        yield landmark_filter.step(frame) if landmark_filter is not None else frame
    finally:
        if image_landmarker is not None:
            image_landmarker.close()
