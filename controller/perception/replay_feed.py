"""A recording replayed on the caller's clock, deterministically: every value exactly as recorded.

The recording's first frame is placed at ``start_s`` and ``latest(now_s)`` returns the newest frame
stamped at or before ``now_s``.
"""

from __future__ import annotations

import bisect
from pathlib import Path

from controller.clock import Clock
from controller.messages import HandFrame, HandReading
from controller.perception.camera import CameraModel
from controller.perception.feed import FrameReader, Stats, retimed
from controller.perception.recording import RecordingHeader, iter_frames, read_header


class ReplayFeed:
    """A recording replayed on the caller's clock, its first frame at ``start_s``.

    With ``start_s=None`` the first frame is placed at ``clock.now_s()`` when ``start`` is called, so
    time spent before the loop starts (connecting to a drone) does not eat into the recording.
    A recording's torn last line is dropped with a warning; damage elsewhere raises RecordingError (exit 2).
    ``reader`` reads every frame once, here, before the loop starts, with the recording's camera.
    """

    def __init__(
        self,
        recording_path: str | Path,
        start_s: float | None,
        clock: Clock | None = None,
        *,
        reader: FrameReader,
    ) -> None:
        if start_s is None and clock is None:
            raise ValueError("a replay placed at start() needs the clock to read then")
        self.path = Path(recording_path)
        self.header: RecordingHeader = read_header(self.path)
        self.error: str | None = None
        # A torn last line is dropped with a warning; any other damage is refused here, before a flight.
        self._recorded: list[HandReading] = [reader(frame, self.header.camera) for frame in iter_frames(self.path)]
        self._clock = clock
        self._frames: list[HandReading] = []
        self._times_s: list[float] = []
        self._last_now_s = float("-inf")
        self._returned: set[int] = set()
        self._started = False
        if start_s is not None:
            self._place(start_s)

    def _place(self, start_s: float) -> None:
        frames = self._recorded
        offset_s = start_s - frames[0].t_s if frames else 0.0
        # Adding an offset of exactly 0.0 leaves every t_s bit-identical to the recording.
        self._frames = [retimed(f, f.t_s + offset_s) for f in frames] if offset_s else list(frames)
        self._times_s = [f.t_s for f in self._frames]

    @property
    def camera(self) -> CameraModel:
        return self.header.camera

    @property
    def frames(self) -> list[HandReading]:
        """Every frame's reading, rebased to the caller's clock."""
        return list(self._frames)

    def start(self) -> None:
        if not self._started and self._clock is not None and not self._times_s:
            self._place(self._clock.now_s())
        self._started = True

    def latest(self, now_s: float) -> HandReading | None:
        if now_s > self._last_now_s:  # max() without its call: every tick
            self._last_now_s = now_s
        index = bisect.bisect_right(self._times_s, now_s) - 1
        if index < 0:
            return None
        self._returned.add(index)
        return self._frames[index]

    def frames_after(self, after_s: float, now_s: float) -> list[HandFrame]:
        """Every frame with ``after_s < t_s <= now_s``, oldest first (to record all, not just the newest)."""
        window = self._frames[bisect.bisect_right(self._times_s, after_s) : bisect.bisect_right(self._times_s, now_s)]
        return [reading.frame for reading in window]

    @property
    def ready(self) -> bool:
        """A recording is read whole when opened."""
        return True

    @property
    def finished(self) -> bool:
        return not self._frames or self._last_now_s >= self._times_s[-1]

    def stats(self) -> Stats:
        return {
            "frames_total": len(self._frames),
            "frames_returned": len(self._returned),
            "frames_skipped": (max(self._returned) + 1 - len(self._returned)) if self._returned else 0,
        }

    def stop(self) -> None:
        self._started = False
