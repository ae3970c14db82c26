"""Hand feeds: the newest HandFrame for the control loop, without ever making it wait.

The interface every feed offers (``HandFeed``), the per-frame reader a feed may run beside perception
(``FrameReader``), and what both kinds share. ``open_feed.py`` picks the feed for a source spec. Two kinds:
- ReplayFeed (replay_feed.py) plays a recording back on the caller's clock, deterministically.
- LiveFeed (live_feed.py) runs capture, MediaPipe and the landmark filter off the caller's thread, in a
  worker process pinned to one core; newest frame wins; failures end it with ``error`` set.

Every HandFrame a feed returns carries ``t_s`` on the caller's clock. Given a ``FrameReader``, a feed
also fills in each frame's ``analysis`` where the frame is made, off the caller's thread: the worker
process for a live source, the loading of a recording for a replay.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

from controller.messages import FrameAnalysis, HandFrame, HandPose, frozen_array
from controller.perception.camera import CameraModel

Stats = dict[str, float | int]


@runtime_checkable
class HandFeed(Protocol):
    """What the daemon reads hands from."""

    error: str | None

    def start(self) -> None: ...

    def latest(self, now_s: float) -> HandFrame | None:
        """The newest frame with ``t_s <= now_s`` (caller's clock), or None; never blocks."""
        ...

    @property
    def finished(self) -> bool:
        """The source is exhausted (end of video/recording, camera gone, error) and nothing newer is left."""
        ...

    def stats(self) -> Stats: ...

    def stop(self) -> None: ...

    @property
    def camera(self) -> CameraModel | None:
        """The camera that saw the frames (a recording's header; a live source's real image size)."""
        ...

    def frames_after(self, after_s: float, now_s: float) -> list[HandFrame]:
        """Every frame with ``after_s < t_s <= now_s``, oldest first (to record all, not just the newest)."""
        ...


class FrameReader(Protocol):
    """Per-frame work done beside perception (controller/flight/frame_analysis.py); picklable."""

    def __call__(self, frame: HandFrame, camera: CameraModel) -> HandFrame: ...


def retimed(frame: HandFrame, t_s: float) -> HandFrame:
    """``frame`` stamped ``t_s`` on the caller's clock, its analysis's palm pose too."""
    analysis = frame.analysis
    if analysis is not None and analysis.palm is not None:
        palm = analysis.palm
        moved = HandPose(
            t_s=palm.t_s + (t_s - frame.t_s),
            position_m=frozen_array(palm.position_m, (3,)),  # frozen again: a pipe's copy is writable
            rotation=frozen_array(palm.rotation, (3, 3)),
            method=palm.method,
        )
        analysis = FrameAnalysis(pose=analysis.pose, palm=moved)
    return dataclasses.replace(frame, t_s=t_s, analysis=analysis)
