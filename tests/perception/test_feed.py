"""The live feed: capture and MediaPipe off the caller's thread, newest frame wins, failures end it."""

from __future__ import annotations

import gc
import math
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from controller.clock import FakeClock, MonotonicClock
from controller.messages import HandReading
from controller.perception import sources
from controller.perception.feed import HandFeed
from controller.perception.live_feed import LiveFeed, _how_it_ended, _LatestSlot
from controller.perception.open_feed import open_feed
from controller.perception.sources import CapturedFrame, FrameSource, SourceError
from controller.profile import Profile
from controller.trajectory.hand_reader import HandReader


def _run_until_finished(
    feed: LiveFeed, clock: FakeClock | MonotonicClock, timeout_s: float, readings: list[HandReading] | None = None
) -> list[int]:
    """Poll like the control loop does; return the frame indices seen (their readings into ``readings``)."""
    seen: list[int] = []
    deadline = time.monotonic() + timeout_s
    while not feed.finished and time.monotonic() < deadline:
        reading = feed.latest(clock.now_s() if isinstance(clock, MonotonicClock) else 1e9)
        if reading is not None and (not seen or seen[-1] != reading.frame.frame_index):
            seen.append(reading.frame.frame_index)
            if readings is not None:
                readings.append(reading)
        time.sleep(0.02)
    return seen


def test_that_every_frame_of_a_video_is_processed_in_order_when_not_paced(
    shared_data: Path, model_path: Path, profile: Profile
) -> None:
    clock = FakeClock(50.0)
    feed = LiveFeed(
        str(shared_data / "video" / "open_hand_moving_640x360.mp4"),
        profile,
        clock,
        50.0,
        realtime=False,
        use_process=False,
        reader=HandReader(profile),
    )
    assert isinstance(feed, HandFeed)
    feed.start()
    _run_until_finished(feed, clock, timeout_s=120.0)
    feed.stop()
    stats = feed.stats()
    assert feed.finished and feed.error is None
    assert stats["frames_processed"] == 202 and stats["frames_dropped"] == 0
    assert stats["frames_with_hand"] == 202
    last = feed.latest(1e9)
    assert last is not None and last.frame.frame_index == 201
    assert last.t_s == pytest.approx(50.0 + 8.04)  # the container's last timestamp, on the caller's clock
    assert [f.frame_index for f in feed.frames_after(50.0, 1e9)] == list(range(1, 202))  # all after the first
    assert feed.latest(49.9) is None
    assert feed.camera is not None and feed.camera.width_px == 640
    # Each frame was read in the worker: its pose, and its palm pose stamped on the caller's clock.
    assert last.pose is not None and last.palm is not None
    assert last.palm.t_s == last.t_s and stats["reading_ms_mean"] > 0.0


def test_that_a_paced_process_feed_delivers_frames_on_the_callers_clock(
    shared_data: Path, model_path: Path, profile: Profile
) -> None:
    clock = MonotonicClock()
    feed = LiveFeed(str(shared_data / "images" / "mediapipe-samples"), profile, clock, reader=HandReader(profile))
    feed.start()
    readings: list[HandReading] = []
    seen = _run_until_finished(feed, clock, timeout_s=120.0, readings=readings)
    feed.stop()
    assert feed.error is None and feed.finished
    assert seen and seen == sorted(seen)
    stats = feed.stats()
    assert stats["frames_captured"] == 4
    assert stats["frames_processed"] + stats["frames_dropped"] == 4
    last = feed.latest(clock.now_s())
    assert last is not None and last.t_s <= clock.now_s()
    # The reader crossed into the worker process and its readings came back with the frames.
    assert all((r.pose is not None) == bool(r.frame.hands) for r in readings)
    assert any(r.pose is not None for r in readings)


@pytest.mark.parametrize("use_process", [False, True])
def test_that_a_live_video_starts_where_the_loop_starts_reading_however_long_the_setup(
    shared_data: Path, model_path: Path, profile: Profile, use_process: bool
) -> None:
    """A video played as if live starts at the caller's first read: the daemon's setup after the feed starts
    (libraries joining, the heap frozen: seconds on a loaded machine) outlasting the model's loading costs it none of
    its opening frames. Before, it started once the model had loaded, and 1.5 s more of setup lost frames 0-34."""
    clock = MonotonicClock()
    video = str(shared_data / "video" / "open_hand_moving_640x360.mp4")
    feed = LiveFeed(video, profile, clock, use_process=use_process, reader=HandReader(profile))
    feed.start()
    deadline = time.monotonic() + 60.0
    while not feed.ready and time.monotonic() < deadline:
        time.sleep(0.01)
    assert feed.ready and feed.error is None
    time.sleep(1.5)  # the caller's setup goes on, the model loaded
    first_read_s = clock.now_s()
    assert feed.latest(first_read_s) is None  # nothing was played while nobody read
    while len(feed.frames_after(-math.inf, clock.now_s())) < 3 and time.monotonic() < deadline:
        feed.latest(clock.now_s())
        time.sleep(0.02)
    feed.stop()
    # Every frame that came (a loaded machine's worker may drop some later ones, as a camera's): the first is the
    # video's first, its t=0 at the first read.
    received = feed.frames_after(-math.inf, clock.now_s())
    assert feed.error is None and len(received) >= 3
    assert received[0].frame_index == 0 and received[0].t_s == first_read_s


def test_that_a_live_video_read_before_its_model_loads_starts_whatever_shared_values_come_after(
    shared_data: Path, model_path: Path, profile: Profile
) -> None:
    """The start the first read writes for the worker process stays the feed's: were its shared block freed at that
    read, the next shared value made (a second feed's, say) would take the block and reset it under the waiting
    worker, and the video would never start, with no error."""
    clock = MonotonicClock()
    video = str(shared_data / "video" / "open_hand_moving_640x360.mp4")
    feed = LiveFeed(video, profile, clock, use_process=True, reader=HandReader(profile))
    feed.start()
    assert feed.latest(clock.now_s()) is None  # read at once, long before the model has loaded
    gc.collect()
    later = [multiprocessing.get_context("spawn").RawValue("d", math.nan) for _ in range(4)]
    deadline = time.monotonic() + 60.0
    while not feed.frames_after(-math.inf, clock.now_s()) and time.monotonic() < deadline and feed.error is None:
        feed.latest(clock.now_s())
        time.sleep(0.02)
    feed.stop()
    assert feed.error is None and feed.frames_after(-math.inf, clock.now_s()), "the video never started"
    assert all(math.isnan(value.value) for value in later)


@pytest.mark.parametrize("use_process", [False, True])
def test_that_an_unreadable_video_ends_the_feed_with_an_error_not_a_hang(
    tmp_path: Path, profile: Profile, use_process: bool
) -> None:
    broken = tmp_path / "broken.mp4"
    broken.write_bytes(b"\x00garbage" * 500)
    clock = MonotonicClock()
    feed = LiveFeed(str(broken), profile, clock, use_process=use_process, reader=HandReader(profile))
    feed.start()
    _run_until_finished(feed, clock, timeout_s=60.0)
    feed.stop()
    assert feed.finished
    assert feed.error is not None and "cannot be decoded" in feed.error
    assert feed.latest(clock.now_s()) is None


def test_that_a_perception_worker_killed_ends_the_feed_saying_it_was_killed(
    shared_data: Path, model_path: Path, profile: Profile
) -> None:
    """It said "exited unexpectedly (exit code None)": the code was read before the process was reaped."""
    clock = MonotonicClock()
    video = str(shared_data / "video" / "selfie_palm_fist_wave_720x1280_hevc.mp4")
    feed = LiveFeed(video, profile, clock, use_process=True, reader=HandReader(profile))
    feed.start()
    try:
        deadline = time.monotonic() + 60.0
        while feed._worker.pid is None and time.monotonic() < deadline:
            time.sleep(0.02)
        os.kill(feed._worker.pid, signal.SIGKILL)
        _run_until_finished(feed, clock, timeout_s=30.0)
    finally:
        feed.stop()
    assert feed.finished and feed.error == (
        "the perception worker was killed by SIGKILL (out of memory, or another program killed it)"
    )


def _ends_by(number: int) -> None:
    """A worker that ends by this signal, raised on itself (as a crash in native code does)."""
    import faulthandler

    faulthandler.disable()  # (pytest's, inherited: its traceback would only clutter the test's output)
    os.kill(os.getpid(), number)


@pytest.mark.parametrize("ended_by", [signal.SIGSEGV, signal.SIGABRT, signal.SIGBUS, signal.SIGILL])
def test_that_a_worker_that_crashed_is_said_to_have_crashed_not_to_have_been_killed(ended_by: signal.Signals) -> None:
    """Every signal was "killed by ... (out of memory, or another program killed it)": a crash sent one looking for
    another program."""
    worker = multiprocessing.get_context("fork").Process(target=_ends_by, args=(ended_by,))
    worker.start()
    said = _how_it_ended(worker)
    assert said == (
        f"crashed in native code (MediaPipe or OpenCV: {ended_by.name}); "
        "rerun with HANDPILOT_DEBUG=1 to see their logs, and report it"
    )


def test_that_a_missing_model_ends_the_feed_with_the_setup_hint(
    shared_data: Path, profile: Profile, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("HANDPILOT_MODEL", str(tmp_path / "missing.task"))
    clock = MonotonicClock()
    video = str(shared_data / "video" / "open_hand_moving_640x360.mp4")
    feed = LiveFeed(video, profile, clock, use_process=False, reader=HandReader(profile))
    feed.start()
    _run_until_finished(feed, clock, timeout_s=30.0)
    feed.stop()
    assert feed.finished and feed.error is not None and "missing.task" in feed.error


def test_that_a_slow_consumer_drops_frames_and_counts_them() -> None:
    slot = _LatestSlot()
    stop = threading.Event()
    for item in range(5):
        slot.put(item, wait_if_full=False, stop=stop)
    assert slot.take(timeout_s=0.0) == 4
    assert (slot.captured, slot.dropped) == (5, 4)
    assert slot.take(timeout_s=0.0) is None
    slot.finish()
    assert slot.done and slot.take(timeout_s=1.0) is None


def test_that_open_feed_refuses_a_bad_spec(profile: Profile) -> None:
    with pytest.raises(SourceError):
        open_feed("webcam:left", profile, FakeClock(), 0.0, reader=HandReader(profile))


class _HangingCamera(FrameSource):
    """Like a webcam whose driver stops answering: one frame, then read() blocks until closed."""

    def __init__(self, image: np.ndarray) -> None:
        self.name = "webcam:0"
        self.fps = 30.0
        self._image = image
        self._closed = threading.Event()

    def __iter__(self) -> Iterator[CapturedFrame]:
        yield CapturedFrame(self._image, time.monotonic(), 0, self.name)
        self._closed.wait()  # blocks like a V4L2 read on a vanished device

    def close(self) -> None:
        self._closed.set()


def test_that_a_camera_that_stops_answering_ends_the_feed_instead_of_hanging(
    shared_data: Path, model_path: Path, profile: Profile, monkeypatch: pytest.MonkeyPatch
) -> None:
    image = cv2.imread(str(shared_data / "images" / "mediapipe-samples" / "hand_thumb_up.jpg"))
    assert image is not None
    monkeypatch.setattr(sources, "open_source", lambda spec, **kwargs: _HangingCamera(image))
    clock = MonotonicClock()
    feed = LiveFeed("webcam:0", profile, clock, use_process=False, stall_timeout_s=0.5, reader=HandReader(profile))
    feed.start()
    _run_until_finished(feed, clock, timeout_s=60.0)
    feed.stop()
    assert feed.finished
    assert feed.error is not None and "no frame for 0.5 s" in feed.error
    assert feed.stats()["frames_processed"] == 1
