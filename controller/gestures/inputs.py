"""Hand frames from any input the gesture commands accept: images, folders, videos, webcams, recordings.

Images and folders run MediaPipe in image mode (every picture on its own); videos and webcams in
video mode (tracking from frame to frame); recordings (``.jsonl``) already hold landmarks and are
read as they are. Source specs are those of ``controller.perception.sources``.
"""

from __future__ import annotations

from collections.abc import Iterator

from controller.messages import HandFrame
from controller.profile import PerceptionProfile


def hand_frames(spec: str, perception: PerceptionProfile, model_path: str | None = None) -> Iterator[HandFrame]:
    """Every frame of the input ``spec`` with the hands MediaPipe finds in it, in order."""
    from controller.perception.sources import parse_source

    parsed = parse_source(spec)
    if parsed.kind == "replay":
        from controller.perception.recording import iter_frames

        yield from iter_frames(parsed.target)
        return
    from controller.perception.landmarker import Landmarker, RunMode
    from controller.perception.quiet import native_stderr_silenced
    from controller.perception.sources import open_source

    mode: RunMode = "image" if parsed.kind == "images" else "video"
    with (
        native_stderr_silenced(),
        open_source(parsed) as source,
        Landmarker(perception, mode, model_path) as landmarker,
    ):
        for captured in source:
            yield landmarker.detect(captured.image_bgr, captured.t_s, captured.index, captured.source)
