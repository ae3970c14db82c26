"""A recording replayed on the caller's clock, deterministically: every value exactly as recorded.

The recording's first frame is placed at ``start_s`` (or at the loop's first read) and ``latest(now_s)``
returns the newest frame stamped at or before ``now_s``.
"""

from __future__ import annotations

import bisect
import gc
from pathlib import Path

from controller.messages import HandFrame, HandReading
from controller.perception.camera import CameraModel
from controller.perception.feed import FrameReader, Stats, retimed
from controller.perception.recording import RecordingHeader, iter_frames, read_header
from controller.scheduling import Worker, freeze_the_heap

# Frames stamped on the worker after one tick: ~6 ms at 6 us a frame on this project's VM, inside the loop's 49 ms
# sleep, so a long recording (9000 frames in 5 minutes) is stamped over a few ticks, never while one computes.
STAMP_SLICE_FRAMES = 1000


class ReplayFeed:
    """A recording replayed on the caller's clock, its first frame at ``start_s``.

    With ``start_s=None`` the first frame is placed at the first ``latest`` after ``start`` (the loop's
    first tick), so nothing spent before the loop reads it (connecting to a drone, loading libraries,
    a loaded machine) eats into the recording: its first gesture is read whatever the load.
    A recording's torn last line is dropped with a warning; damage elsewhere raises RecordingError (exit 2).
    ``reader`` reads every frame once, here, before the loop starts, with the recording's camera.

    Placing costs the read next to nothing: it fixes the offset from the recording's time to the caller's
    clock, and every frame is stamped on that clock once, on the ``worker`` given to ``start`` (the daemon's
    off-tick thread on the real clock: a slice of frames after each tick from the one that placed it; at once
    without a worker), and the last slice freezes them with the heap the daemon froze. The loop itself stamps only a
    frame it needs before the worker has (the first read's own).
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
        self._recorded_s = [reading.frame.t_s for reading in self._recorded]  # the recording's own times
        self._count = len(self._recorded)
        self._stamped: list[HandReading | None] = [None] * self._count  # on the caller's clock, once placed
        self._offset_s: float | None = None  # recording time to the caller's clock, once placed
        self._last_now_s = float("-inf")
        self._returned: set[int] = set()
        self._started = False
        self._worker: Worker | None = None
        self._posted = 0  # frames handed to the worker to stamp (all of them without one)
        if start_s is not None:
            self._place(start_s)

    def _place(self, start_s: float) -> float:
        """Put the first frame at ``start_s``: the offset now (returned); without a worker, every frame's stamp too."""
        offset_s = self._offset_s = start_s - self._recorded_s[0] if self._recorded else 0.0
        if self._worker is None:
            self._stamp_range(0, self._count)
            self._posted = self._count
        return offset_s

    def _post_slice(self, worker: Worker) -> None:
        """The next ``STAMP_SLICE_FRAMES`` frames, to be stamped on ``worker`` after this tick."""
        start = self._posted
        self._posted = end = min(start + STAMP_SLICE_FRAMES, self._count)
        worker.post(self._stamp_range, start, end)

    def _stamp_range(self, start: int, end: int) -> None:
        """Frames ``start`` to ``end`` (not included) that are not stamped yet, stamped. The worker's last slice
        then collects and freezes the heap again when it was frozen (the daemon freezes it before the first tick,
        before these copies were made): else every later full collection walks them (docs/realtime.md)."""
        for index in range(start, end):
            if self._stamped[index] is None:
                self._stamp(index)
        if end == self._count and self._worker is not None and gc.get_freeze_count():
            freeze_the_heap()

    def _stamp(self, index: int) -> HandReading:
        """Frame ``index`` on the caller's clock, kept; an offset of exactly 0.0 leaves it as recorded."""
        recorded = self._recorded[index]
        offset_s = self._offset_s
        reading = retimed(recorded, self._recorded_s[index] + offset_s) if offset_s else recorded
        self._stamped[index] = reading
        return reading

    def _count_until(self, now_s: float, offset_s: float) -> int:
        """How many frames are stamped at or before ``now_s``: the stamp (recording time + offset, as rounded)
        decides, not the recording time against ``now_s - offset_s``, which can round the other way."""
        times_s, count = self._recorded_s, bisect.bisect_right(self._recorded_s, now_s - offset_s)
        while count and times_s[count - 1] + offset_s > now_s:
            count -= 1
        while count < self._count and times_s[count] + offset_s <= now_s:
            count += 1
        return count

    @property
    def camera(self) -> CameraModel:
        return self.header.camera

    @property
    def frames(self) -> list[HandReading]:
        """Every frame's reading, on the caller's clock (empty until placed)."""
        if self._offset_s is None:
            return []
        return [reading or self._stamp(index) for index, reading in enumerate(self._stamped)]

    def start(self, worker: Worker | None = None) -> None:
        self._worker = worker
        self._started = True

    def latest(self, now_s: float) -> HandReading | None:
        offset_s = self._offset_s
        if offset_s is None:
            if not self._started:
                return None
            offset_s = self._place(now_s)  # placed at the first read, not at start
        if self._posted < self._count and self._worker is not None:  # a slice a tick until every frame is stamped
            self._post_slice(self._worker)
        if now_s > self._last_now_s:  # max() without its call: every tick
            self._last_now_s = now_s
        index = self._count_until(now_s, offset_s) - 1
        if index < 0:
            return None
        self._returned.add(index)
        return self._stamped[index] or self._stamp(index)

    def frames_after(self, after_s: float, now_s: float) -> list[HandFrame]:
        """Every frame with ``after_s < t_s <= now_s``, oldest first (to record all, not just the newest)."""
        offset_s = self._offset_s
        if offset_s is None:
            return []
        window = range(self._count_until(after_s, offset_s), self._count_until(now_s, offset_s))
        return [(self._stamped[index] or self._stamp(index)).frame for index in window]

    @property
    def ready(self) -> bool:
        """A recording is read whole when opened."""
        return True

    @property
    def finished(self) -> bool:
        offset_s = self._offset_s
        return not self._recorded or (offset_s is not None and self._last_now_s >= self._recorded_s[-1] + offset_s)

    def stats(self) -> Stats:
        return {
            "frames_total": self._count,
            "frames_returned": len(self._returned),
            "frames_skipped": (max(self._returned) + 1 - len(self._returned)) if self._returned else 0,
        }

    def stop(self) -> None:
        self._started = False
