"""A recording replayed on the caller's clock, deterministically: every value exactly as recorded.

The recording's first frame is placed at ``start_s`` (or at the loop's first read) and ``latest(now_s)``
returns the newest frame stamped at or before ``now_s``.
"""

from __future__ import annotations

import bisect
from pathlib import Path

from controller.messages import HandFrame, HandReading
from controller.perception.camera import CameraModel
from controller.perception.feed import FrameReader, Stats, retimed
from controller.perception.recording import RecordingHeader, iter_frames, read_header


class ReplayFeed:
    """A recording replayed on the caller's clock, its first frame at ``start_s``.

    With ``start_s=None`` the first frame is placed at the first ``latest`` after ``start`` (the loop's
    first tick), so nothing spent before the loop reads it (connecting to a drone, loading libraries,
    a loaded machine) eats into the recording: its first gesture is read whatever the load.
    A recording's torn last line is dropped with a warning; damage elsewhere raises RecordingError (exit 2).
    ``reader`` reads every frame once, here, before the loop starts, with the recording's camera.
    """

    def __init__(
        self,
        recording_path: str | Path,
        start_s: float | None,
        *,
        reader: FrameReader,
    ) -> None:
        self.path = Path(recording_path)
        self.header: RecordingHeader = read_header(self.path)
        self.error: str | None = None
        # A torn last line is dropped with a warning; any other damage is refused here, before a flight.
        self._recorded: list[HandReading] = [reader(frame, self.header.camera) for frame in iter_frames(self.path)]
        self._offset_s: float | None = None  # recording time to the caller's clock, once placed
        self._times_s: list[float] = []
        self._newest: tuple[int, HandReading] | None = None  # the last frame handed out, rebased
        self._last_now_s = float("-inf")
        self._returned: set[int] = set()
        self._started = False
        if start_s is not None:
            self._place(start_s)

    def _place(self, start_s: float) -> None:
        """Rebase the recording's times to put its first frame at ``start_s``; frames are rebased as handed out
        (a few microseconds each), so that placing on the loop's first tick costs that tick next to nothing."""
        self._offset_s = start_s - self._recorded[0].t_s if self._recorded else 0.0
        self._times_s = [f.t_s + self._offset_s for f in self._recorded]

    def _rebased(self, index: int) -> HandReading:
        recorded = self._recorded[index]
        # Adding an offset of exactly 0.0 leaves every t_s bit-identical to the recording.
        return recorded if not self._offset_s else retimed(recorded, self._times_s[index])

    @property
    def camera(self) -> CameraModel:
        return self.header.camera

    @property
    def frames(self) -> list[HandReading]:
        """Every frame's reading, rebased to the caller's clock (empty until placed)."""
        return [self._rebased(index) for index in range(len(self._times_s))]

    def start(self) -> None:
        self._started = True

    def latest(self, now_s: float) -> HandReading | None:
        if self._offset_s is None and self._started:  # placed at the first read, not at start
            self._place(now_s)
        if now_s > self._last_now_s:  # max() without its call: every tick
            self._last_now_s = now_s
        index = bisect.bisect_right(self._times_s, now_s) - 1
        if index < 0:
            return None
        self._returned.add(index)
        if self._newest is None or self._newest[0] != index:
            self._newest = (index, self._rebased(index))
        return self._newest[1]

    def frames_after(self, after_s: float, now_s: float) -> list[HandFrame]:
        """Every frame with ``after_s < t_s <= now_s``, oldest first (to record all, not just the newest)."""
        window = range(bisect.bisect_right(self._times_s, after_s), bisect.bisect_right(self._times_s, now_s))
        return [self._rebased(index).frame for index in window]

    @property
    def ready(self) -> bool:
        """A recording is read whole when opened."""
        return True

    @property
    def finished(self) -> bool:
        return not self._recorded or (self._offset_s is not None and self._last_now_s >= self._times_s[-1])

    def stats(self) -> Stats:
        return {
            "frames_total": len(self._recorded),
            "frames_returned": len(self._returned),
            "frames_skipped": (max(self._returned) + 1 - len(self._returned)) if self._returned else 0,
        }

    def stop(self) -> None:
        self._started = False
