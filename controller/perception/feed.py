"""Hand feeds: the newest frame, read, for the control loop, without ever making it wait.

The interface every feed offers (``HandFeed``), the hand-reading stage a feed runs where its frames are
made (``FrameReader``), and what both kinds share. ``open_feed.py`` picks the feed for a source spec. Two kinds:
- ReplayFeed (replay_feed.py) plays a recording back on the caller's clock, deterministically.
- LiveFeed (live_feed.py) runs capture, MediaPipe and the landmark filter off the caller's thread, in a
  worker process pinned to one core; newest frame wins; failures end it with ``error`` set.

Perception makes ``HandFrame`` values and nothing else; the feed passes each through its reader once,
off the caller's thread (the worker process for a live source, the loading of a recording for a
replay), and hands the caller the ``HandReading``. Everything a feed returns carries ``t_s`` on the
caller's clock.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

from controller.messages import HandFrame, HandPose, HandReading
from controller.perception.camera import CameraModel
from controller.scheduling import Worker

Stats = dict[str, float | int]


@runtime_checkable
class HandFeed(Protocol):
    """What the daemon reads hands from."""

    error: str | None

    def start(self, worker: Worker | None = None) -> None:
        """Start the source; what the feed has to do once the loop reads it goes to ``worker`` (the daemon's
        off-tick thread on the real clock; None: at once): a replay's stamping of its frames on the caller's clock."""
        ...

    def latest(self, now_s: float) -> HandReading | None:
        """The newest frame's reading with ``t_s <= now_s`` (caller's clock), or None; never blocks."""
        ...

    @property
    def ready(self) -> bool:
        """The source is open and its frames can come (a camera opened, the model loaded)."""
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
        """Every frame (as perception made it) with ``after_s < t_s <= now_s``, oldest first (to record all)."""
        ...


class FrameReader(Protocol):
    """The hand-reading stage (controller/trajectory/hand_reader.py): a frame into its reading; picklable."""

    def __call__(self, frame: HandFrame, camera: CameraModel) -> HandReading: ...


def retimed(reading: HandReading, t_s: float) -> HandReading:
    """``reading`` stamped ``t_s`` on the caller's clock: its frame and its palm pose alike."""
    palm = reading.palm
    if palm is not None:
        palm = dataclasses.replace(palm, t_s=palm.t_s + (t_s - reading.frame.t_s))
    return HandReading(dataclasses.replace(reading.frame, t_s=t_s), reading.pose, palm)


def freeze_in_place(frame: HandFrame, palm: HandPose | None) -> None:
    """Make the arrays of a frame and palm pose that came through a pipe read-only again (a pipe's copy is
    writable, and nobody else holds it: no copy needed)."""
    arrays = [array for hand in frame.hands for array in (hand.image, hand.world_m) if array is not None]
    if palm is not None:
        arrays += [array for array in (palm.position_m, palm.rotation, palm.rays) if array is not None]
    for array in arrays:
        array.flags.writeable = False
