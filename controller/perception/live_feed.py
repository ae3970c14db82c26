"""The live feed: capture, MediaPipe, the landmark filter and the hand reading off the caller's thread.

By default the work runs in a separate process pinned to one CPU core (measured in
../shared/notes/libraries.md to keep a 20 Hz loop on the other core on time; a thread shares the GIL
and MediaPipe's worker threads with it). The worker passes each HandFrame it makes through the feed's
reader (the hand-reading stage) and sends the reading: newest frame wins. Capture keeps only the newest image: when inference is slower
than the camera, older images are dropped and counted, never queued. Video files and image sequences
are paced in real time by their timestamps. Failures (camera gone, unreadable file, worker crash) end
the feed with ``finished`` True and ``error`` set; nothing blocks.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import math
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

from controller.clock import Clock
from controller.errors import HandpilotError, warn_on_stderr
from controller.messages import HandFrame, HandReading
from controller.perception.camera import CameraModel
from controller.perception.feed import FrameReader, Stats, freeze_in_place, retimed
from controller.perception.sources import SourceSpec, parse_source
from controller.profile import Profile
from controller.scheduling import Worker, set_realtime_priority
from controller.stop_signals import STOP_SIGNALS

_FIRST_FRAME_ALLOWANCE_S = 7.0  # on top of stall_timeout_s, for the first frame of a source
_FIRST_READ_POLL_S = 0.002  # how often a paced source waiting for the caller's first read looks for it
_HEARTBEAT_S = 0.5  # a worker with nothing to send says it is alive this often (stats)
PREVIEW_RATE_HZ = 10.0  # camera previews for the live view, at most (encoded in the worker)
PREVIEW_JPEG_QUALITY = 70


def encode_preview(image_bgr: Any, width_px: int) -> bytes:
    """The image downscaled to ``width_px`` wide, as JPEG (for the live view; never on the loop's thread)."""
    import cv2

    height_px, full_width_px = image_bgr.shape[:2]
    if full_width_px > width_px:
        size = (width_px, max(1, round(height_px * width_px / full_width_px)))
        image_bgr = cv2.resize(image_bgr, size, interpolation=cv2.INTER_AREA)
    ok, encoded = cv2.imencode(".jpg", image_bgr, [cv2.IMWRITE_JPEG_QUALITY, PREVIEW_JPEG_QUALITY])
    return bytes(encoded) if ok else b""


# --- live: the worker (runs in a child process or a thread) -----------------------------------------


@dataclasses.dataclass(frozen=True, slots=True)
class _WorkerConfig:
    spec: SourceSpec
    profile: Profile
    model_path: str | None
    start_mono_s: float  # where a video's t=0 falls on time.monotonic(), unless it waits for the first read
    realtime: bool
    stall_timeout_s: float
    worker_cpu: int | None
    silence_native_logs: bool
    reader: FrameReader
    preview_width_px: int = 0  # > 0: also send a JPEG of the image this wide, at most PREVIEW_RATE_HZ
    # A paced source placed at the caller's first read: a shared double, NaN until that read writes its
    # time.monotonic() (a plain memory write on the caller's side, polled here: no pipe, no lock on the loop).
    first_read_mono_s: Any = None


class _LatestSlot:
    """One-image mailbox between capture and inference: a new image replaces an unprocessed one."""

    def __init__(self) -> None:
        self._condition = threading.Condition()
        self._item: Any = None
        self.captured = 0
        self.dropped = 0
        self.done = False
        self.error: str | None = None
        self.last_progress_mono_s = time.monotonic()  # when capture last delivered, or is due to

    def expect_by(self, due_mono_s: float) -> None:
        """A paced source is waiting, on purpose, for its next timestamp: that is no stall."""
        with self._condition:
            self.last_progress_mono_s = max(self.last_progress_mono_s, due_mono_s)

    def put(self, item: Any, wait_if_full: bool, stop: threading.Event) -> None:
        with self._condition:
            while wait_if_full and self._item is not None and not stop.is_set():
                self._condition.wait(0.1)
            if self._item is not None:
                self.dropped += 1
            self._item = item
            self.captured += 1
            self.last_progress_mono_s = time.monotonic()
            self._condition.notify_all()

    def finish(self, error: str | None = None) -> None:
        with self._condition:
            self.done = True
            self.error = error
            self._condition.notify_all()

    def take(self, timeout_s: float) -> Any:
        with self._condition:
            if self._item is None and not self.done:
                self._condition.wait(timeout_s)
            item, self._item = self._item, None
            self._condition.notify_all()
            return item


def _one_line(error: HandpilotError) -> str:
    return f"{error.message} (hint: {error.hint})" if error.hint else error.message


def _capture_loop(
    config: _WorkerConfig, source: Any, slot: _LatestSlot, stop: threading.Event, start_mono_s: float
) -> None:
    """Read the source into the slot; video and stills wait for their timestamp when ``realtime``."""
    paced = config.realtime and config.spec.kind in ("video", "images")
    try:
        for frame in source:
            if stop.is_set():
                break
            if paced:
                due_mono_s = start_mono_s + frame.t_s
                slot.expect_by(due_mono_s)
                delay_s = due_mono_s - time.monotonic()
                if delay_s > 0 and stop.wait(delay_s):
                    break
            slot.put(frame, wait_if_full=not config.realtime, stop=stop)
    except HandpilotError as exc:
        slot.finish(_one_line(exc))
        return
    except Exception as exc:  # a decoder failure must end the feed, not hang it
        slot.finish(f"{config.spec}: capture failed: {type(exc).__name__}: {exc}")
        return
    slot.finish()


def _await_first_read(first_read_mono_s: Any, stop: threading.Event, heartbeat: Callable[[], None]) -> float | None:
    """The caller's first read on time.monotonic(), once it has read (None: stopped before); ``heartbeat`` meanwhile."""
    last_heartbeat_mono_s = time.monotonic()
    while not stop.wait(_FIRST_READ_POLL_S):
        read_mono_s = float(first_read_mono_s.value)
        if not math.isnan(read_mono_s):
            return read_mono_s
        if time.monotonic() - last_heartbeat_mono_s > _HEARTBEAT_S:
            heartbeat()
            last_heartbeat_mono_s = time.monotonic()
    return None


def _run_worker(config: _WorkerConfig, emit: Callable[[tuple[Any, ...]], None], stop: threading.Event) -> None:
    """Open the source and the landmarker, then process the newest image until the source ends."""
    from controller.perception.filter import LandmarkFilter
    from controller.perception.landmarker import Landmarker, RunMode
    from controller.perception.sources import open_source

    camera = config.profile.camera
    notes: list[str] = []  # the capture thread's warnings (a video that ended early), sent from this thread
    try:
        source = open_source(
            config.spec, fps=camera.fps, width_px=camera.width_px, height_px=camera.height_px, warn=notes.append
        )
    except HandpilotError as exc:
        emit(("error", _one_line(exc)))
        return
    processed = with_hand = 0
    inference_s = reading_s = 0.0
    cameras: dict[tuple[int, int], CameraModel] = {}
    slot = _LatestSlot()
    capture: threading.Thread | None = None
    try:
        mode: RunMode = "image" if config.spec.kind == "images" else "video"
        with Landmarker(config.profile.perception, mode=mode, model_path=config.model_path) as landmarker:
            landmark_filter = LandmarkFilter(config.profile.perception.filter)
            loaded_mono_s = time.monotonic()

            def stats() -> Stats:
                return {
                    "frames_captured": slot.captured,
                    "frames_processed": processed,
                    "frames_dropped": slot.dropped,
                    "frames_with_hand": with_hand,
                    "inference_ms_mean": 1000.0 * inference_s / processed if processed else 0.0,
                    "reading_ms_mean": 1000.0 * reading_s / processed if processed else 0.0,
                    "retries_attempted": landmarker.retries_attempted,
                    "retries_succeeded": landmarker.retries_succeeded,
                    "tracks_started": landmark_filter.stats.tracks_started,
                    "frames_gated": landmark_filter.stats.gated,
                    "frames_predicted": landmark_filter.stats.predicted,
                }

            emit(("ready", {"fps": source.fps}))
            start_mono_s = config.start_mono_s
            if config.first_read_mono_s is not None:  # placed at the caller's first read
                first_read_mono_s = _await_first_read(config.first_read_mono_s, stop, lambda: emit(("stats", stats())))
                if first_read_mono_s is None:
                    return
                start_mono_s = first_read_mono_s
            # A paced video starts when asked, or once the model is loaded if that is later: no frame is lost to startup.
            if config.realtime:
                start_mono_s = max(start_mono_s, loaded_mono_s)
            emit(("start", start_mono_s))
            capture = threading.Thread(
                target=_capture_loop, args=(config, source, slot, stop, start_mono_s), daemon=True
            )
            slot.expect_by(time.monotonic() + _FIRST_FRAME_ALLOWANCE_S)  # a webcam may take a moment to wake
            capture.start()
            last_stats_mono_s = time.monotonic()
            last_preview_mono_s = float("-inf")

            while not stop.is_set():
                frame = slot.take(timeout_s=0.1)
                now_mono_s = time.monotonic()
                if frame is None:
                    if slot.done:
                        for note in notes:
                            emit(("warning", note))
                        emit(("error", slot.error) if slot.error else ("end", stats()))
                        return
                    if now_mono_s - slot.last_progress_mono_s > config.stall_timeout_s:
                        emit(("error", f"{config.spec}: no frame for {config.stall_timeout_s:g} s (camera unplugged?)"))
                        return
                    if now_mono_s - last_stats_mono_s > _HEARTBEAT_S:
                        emit(("stats", stats()))
                        last_stats_mono_s = now_mono_s
                    continue
                started_s = time.perf_counter()
                hand_frame = landmarker.detect(frame.image_bgr, frame.t_s, frame.index, str(config.spec))
                hand_frame = landmark_filter.step(hand_frame)
                inference_s += time.perf_counter() - started_s
                started_s = time.perf_counter()
                size = (hand_frame.width_px, hand_frame.height_px)
                if size not in cameras:
                    cameras[size] = CameraModel.from_profile(config.profile.camera, *size)
                reading = config.reader(hand_frame, cameras[size])
                reading_s += time.perf_counter() - started_s
                processed += 1
                with_hand += bool(hand_frame.hands)
                emit(("frame", hand_frame, stats(), reading.pose, reading.palm))
                last_stats_mono_s = now_mono_s
                if config.preview_width_px > 0 and now_mono_s - last_preview_mono_s >= 1.0 / PREVIEW_RATE_HZ:
                    last_preview_mono_s = now_mono_s
                    emit(("preview", frame.index, encode_preview(frame.image_bgr, config.preview_width_px)))
    except HandpilotError as exc:
        emit(("error", _one_line(exc)))
    except Exception as exc:
        emit(("error", f"{config.spec}: perception failed: {type(exc).__name__}: {exc}"))
    finally:
        stop.set()
        if capture is not None:
            capture.join(timeout=2.0)
        source.close()


# The signals a process raises on itself when its native code fails (a bad pointer, an abort()), not another's kill
CRASH_SIGNALS = frozenset({signal.SIGSEGV, signal.SIGABRT, signal.SIGBUS, signal.SIGILL, signal.SIGFPE})


def _how_it_ended(worker: Any) -> str:
    """How the worker process ended, once reaped: its pipe closes a moment before its exit code is known."""
    if worker is not None:
        worker.join(timeout=1.0)
    code = getattr(worker, "exitcode", None)
    if code is not None and code < 0:
        try:
            ended_by = signal.Signals(-code)
        except ValueError:
            return f"was killed by signal {-code}"
        if ended_by in CRASH_SIGNALS:  # (the native logs it printed are silenced unless HANDPILOT_DEBUG is set)
            return (
                f"crashed in native code (MediaPipe or OpenCV: {ended_by.name}); "
                "rerun with HANDPILOT_DEBUG=1 to see their logs, and report it"
            )
        if ended_by is signal.SIGKILL:
            return f"was killed by {ended_by.name} (out of memory, or another program killed it)"
        return f"was killed by {ended_by.name} (another program sent it)"
    return f"exited unexpectedly (exit code {code})"


def _process_main(config: _WorkerConfig, connection: Any, control: Any) -> None:
    """Entry point of the worker process: pin to a core, silence native logs, run, report.

    ``control`` is the read end of a pipe from the parent: a message or its closing (the parent
    stopped or died) stops the worker. A pipe, not a multiprocessing.Event: setting an Event that a
    dead process was waiting on blocks forever.
    """
    # Stop signals are the daemon's to handle (it lands first, then stops us through ``control``): a
    # Ctrl-C or a service manager's SIGTERM reaches the whole process group, and must not end the feed; nor may a
    # Ctrl-Z stop it (the daemon lands on it).
    for stop_signal in STOP_SIGNALS:
        signal.signal(stop_signal, signal.SIG_IGN)
    if config.worker_cpu is not None and hasattr(os, "sched_setaffinity"):
        with contextlib.suppress(OSError):
            os.sched_setaffinity(0, {config.worker_cpu})
    if config.silence_native_logs:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
    local_stop = threading.Event()

    def watch_parent() -> None:
        with contextlib.suppress(EOFError, OSError):
            control.recv()
        local_stop.set()

    threading.Thread(target=watch_parent, daemon=True).start()

    def emit(message: tuple[Any, ...]) -> None:
        with contextlib.suppress(BrokenPipeError, EOFError, OSError):
            connection.send(message)

    try:
        _run_worker(config, emit, local_stop)
    finally:
        with contextlib.suppress(OSError):
            connection.close()


def _default_worker_cpu() -> int | None:
    """The last core this process may use, when there are at least two (the loop keeps the others)."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    cores = sorted(os.sched_getaffinity(0))
    return cores[-1] if len(cores) > 1 else None


# --- live: the feed the caller holds ------------------------------------------------------------------


class LiveFeed:
    """Capture + MediaPipe + filter off the caller's thread, newest frame wins.

    ``source_spec``: ``webcam:N``, ``video:PATH``, ``images:PATH`` or a bare path. A video's first
    frame is placed at ``start_s`` on ``clock`` (default: at the first ``latest`` after ``start``, the loop's
    first read, as a replay is), or when the model has loaded if that is later, so that no frame is lost to
    startup, however long the caller's own setup takes after ``start``: played as if live, a video file starts
    where the loop starts reading (until then its worker waits, the model loaded). With
    ``realtime=False`` every frame is processed in order as fast as possible (no pacing, no drops).
    ``use_process=False`` runs the worker in a thread instead of a process. ``reader`` analyses each
    frame with a hand in the worker, beside MediaPipe. ``receiver_priority`` > 0: the thread that
    takes the worker's frames runs at that SCHED_FIFO priority if allowed (for a real-time loop).
    """

    def __init__(
        self,
        source_spec: str,
        profile: Profile,
        clock: Clock,
        start_s: float | None = None,
        *,
        model_path: str | None = None,
        realtime: bool = True,
        use_process: bool = True,
        worker_cpu: int | None = -1,
        stall_timeout_s: float = 3.0,
        startup_timeout_s: float = 60.0,
        buffer_frames: int = 256,
        reader: FrameReader,
        receiver_priority: int = 0,
        preview_width_px: int = 0,
    ) -> None:
        self.spec = parse_source(source_spec)
        if self.spec.kind == "replay":
            raise HandpilotError(f"{source_spec}: a recording is replayed by ReplayFeed", "use open_feed()")
        self.profile = profile
        self.clock = clock
        self.error: str | None = None
        self._start_s = start_s
        self._model_path = model_path
        self._realtime = realtime
        self._use_process = use_process
        self._worker_cpu = _default_worker_cpu() if worker_cpu == -1 else worker_cpu
        self._stall_timeout_s = stall_timeout_s
        self._startup_timeout_s = startup_timeout_s
        self._frames: collections.deque[HandReading] = collections.deque(maxlen=buffer_frames)
        self._lock = threading.Lock()
        self._worker_stats: Stats = {}
        self._received = 0
        self._returned = 0
        self._last_returned_index = -1
        self._last_now_s = float("-inf")
        self._ready = False
        self._started_mono_s = 0.0
        self._startup_s = float("nan")
        self._done = False
        self._size: tuple[int, int] | None = None
        self._offset_s = 0.0  # caller's clock minus time.monotonic()
        self._video_start_s = 0.0
        self._requested_start_mono_s = 0.0
        # a shared double the first read writes, for a paced source placed there; kept for the feed's life: freed,
        # its block would go to the next shared value made and be reset under the waiting worker
        self._first_read: Any = None
        self._awaiting_first_read = False
        self._stop_event: Any = None
        self._worker: Any = None
        self._receiver: threading.Thread | None = None
        self._connection: Any = None
        self._control: Any = None
        self._stopping = False
        self._reader = reader
        self._receiver_priority = receiver_priority
        self._preview_width_px = preview_width_px
        self._preview: tuple[int, bytes] | None = None

    # The caller's side -----------------------------------------------------------------------------

    def start(self, worker: Worker | None = None) -> None:
        """Start the worker; returns at once (frames appear once the model is loaded, ~1-2 s). A live feed
        leaves nothing for ``worker``: its frames come stamped on the caller's clock."""
        if self._worker is not None:
            return
        now_s = self.clock.now_s()
        self._offset_s = now_s - time.monotonic()
        self._video_start_s = now_s if self._start_s is None else self._start_s
        self._requested_start_mono_s = self._video_start_s - self._offset_s
        context = multiprocessing.get_context("spawn")  # fork is unsafe beside MediaPipe's threads
        if self._start_s is None and self._realtime and self.spec.kind in ("video", "images"):
            self._first_read = context.RawValue("d", math.nan)  # placed at the first read (``latest``)
            self._awaiting_first_read = True
        config = _WorkerConfig(
            spec=self.spec,
            profile=self.profile,
            model_path=self._model_path,
            start_mono_s=self._requested_start_mono_s,
            realtime=self._realtime,
            stall_timeout_s=self._stall_timeout_s,
            worker_cpu=self._worker_cpu if self._use_process else None,
            silence_native_logs=not os.environ.get("HANDPILOT_DEBUG"),
            reader=self._reader,
            preview_width_px=self._preview_width_px,
            first_read_mono_s=self._first_read,
        )
        self._started_mono_s = time.monotonic()
        if self._use_process:
            receive_end, send_end = context.Pipe(duplex=False)
            control_receive, control_send = context.Pipe(duplex=False)
            self._worker = context.Process(
                target=_process_main, args=(config, send_end, control_receive), name="handpilot-perception", daemon=True
            )
            self._worker.start()
            send_end.close()
            control_receive.close()
            self._connection = receive_end
            self._control = control_send
            self._receiver = threading.Thread(target=self._receive_loop, name="handpilot-feed-receiver", daemon=True)
            self._receiver.start()
        else:
            self._stop_event = threading.Event()
            self._worker = threading.Thread(
                target=self._thread_main, args=(config,), name="handpilot-perception", daemon=True
            )
            self._worker.start()

    def latest(self, now_s: float) -> HandReading | None:
        with self._lock:
            if self._awaiting_first_read:  # a video played as live starts here, where the loop starts reading
                self._place_at_first_read(now_s)
            if now_s > self._last_now_s:  # max() without its call: every tick
                self._last_now_s = now_s
            for index in range(len(self._frames) - 1, -1, -1):
                reading = self._frames[index]
                if reading.frame.t_s <= now_s:
                    if reading.frame.frame_index != self._last_returned_index:
                        self._returned += 1
                        self._last_returned_index = reading.frame.frame_index
                    return reading
            return None

    def _place_at_first_read(self, now_s: float) -> None:
        """Tell the worker to start the video at ``now_s`` (or once its model is loaded, if later); under the lock."""
        self._video_start_s = now_s
        self._requested_start_mono_s = now_s - self._offset_s
        self._first_read.value = self._requested_start_mono_s  # the worker polls it: a memory write, no wait
        self._awaiting_first_read = False

    def frames_after(self, after_s: float, now_s: float) -> list[HandFrame]:
        """Every buffered frame with ``after_s < t_s <= now_s``, oldest first; never blocks.

        For recording every processed frame rather than the newest per tick; the buffer holds the
        last ``buffer_frames`` frames, so call it at least every few seconds.
        """
        with self._lock:
            return [reading.frame for reading in self._frames if after_s < reading.t_s <= now_s]

    @property
    def finished(self) -> bool:
        with self._lock:
            if not self._done:
                return False
            return not self._frames or self._frames[-1].t_s <= self._last_now_s

    def preview(self) -> tuple[int, bytes] | None:
        """(frame index, JPEG) of the newest camera preview, with ``preview_width_px`` > 0; never blocks."""
        return self._preview

    @property
    def ready(self) -> bool:
        """The source is open and the model loaded."""
        return self._ready

    @property
    def camera(self) -> CameraModel | None:
        """The profile's camera at the source's real image size, once the first frame is in."""
        if self._size is None:
            return None
        return CameraModel.from_profile(self.profile.camera, *self._size)

    def stats(self) -> Stats:
        with self._lock:
            merged: Stats = dict(self._worker_stats)
            merged["frames_received"] = self._received
            merged["frames_returned"] = self._returned
            merged["startup_s"] = self._startup_s
            return merged

    def stop(self) -> None:
        """Stop the worker and wait for it (at most a few seconds, then it is terminated)."""
        self._stopping = True
        if self._stop_event is not None:
            self._stop_event.set()
        if self._control is not None:
            with contextlib.suppress(OSError):
                self._control.close()  # the worker's watcher sees the pipe close and stops
            self._control = None
        worker = self._worker
        if worker is not None:
            worker.join(timeout=3.0)
            if self._use_process and worker.is_alive():
                worker.terminate()
                worker.join(timeout=2.0)
        if self._receiver is not None:
            self._receiver.join(timeout=2.0)
        if self._connection is not None:
            self._connection.close()
            self._connection = None
        with self._lock:
            self._done = True

    def __enter__(self) -> LiveFeed:
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    # The worker's side -----------------------------------------------------------------------------

    def _thread_main(self, config: _WorkerConfig) -> None:
        try:
            _run_worker(config, self._handle, self._stop_event)
        finally:
            with self._lock:
                self._done = True

    def _receive_loop(self) -> None:
        """Drain the worker's pipe; notice a dead or silent worker.

        This thread lives in the caller's process but runs on the worker's core: on the loop's core it
        would be scheduled against the loop and make ticks late by the scheduler's time slice.
        """
        if self._worker_cpu is not None and hasattr(os, "sched_setaffinity"):
            with contextlib.suppress(OSError):
                os.sched_setaffinity(0, {self._worker_cpu})  # 0: this thread only
        if self._receiver_priority > 0:
            # Above MediaPipe on its core: preempted there while holding the GIL, this thread would hold
            # up a real-time loop that waits for it (priority inversion: 30-65 ms stalls, docs/realtime.md).
            # Not allowed: it runs at normal priority, as the loop says once.
            set_realtime_priority(self._receiver_priority)
        last_message_mono_s = time.monotonic()
        while True:
            try:
                has_data = self._connection.poll(0.2)
                message = self._connection.recv() if has_data else None
            except (EOFError, OSError):
                message = None
                if not self._done and not self._stopping:
                    self._fail(f"the perception worker {_how_it_ended(self._worker)}")
                with self._lock:
                    self._done = True
                return
            now_mono_s = time.monotonic()
            if message is not None:
                last_message_mono_s = now_mono_s
                self._handle(message)
                if self._done:
                    return
                continue
            limit_s = self._startup_timeout_s if not self._ready else max(10.0, 3 * self._stall_timeout_s)
            if now_mono_s - last_message_mono_s > limit_s:
                self._fail(f"the perception worker has not answered for {limit_s:g} s")
                return

    def _fail(self, message: str) -> None:
        with self._lock:
            if self.error is None:
                self.error = message
            self._done = True

    def _handle(self, message: tuple[Any, ...]) -> None:
        kind = message[0]
        if kind == "ready":
            self._startup_s = time.monotonic() - self._started_mono_s
            self._ready = True
        elif kind == "start":  # a video's t=0, before its first frame
            if message[1] != self._requested_start_mono_s:  # the model loaded after the start asked for
                self._video_start_s = message[1] + self._offset_s
        elif kind == "frame":
            # The worker's own HandFrame, pickled whole: no parsing or checking here, where the loop may be
            # waiting for the GIL (the landmarks' JSON form cost this thread 4x as long a frame).
            frame, palm = message[1], message[4]
            freeze_in_place(frame, palm)
            reading = HandReading(frame, message[3], palm)
            # Webcam and Tello stamps are time.monotonic() of arrival; video and stills count from their start.
            arrival = self.spec.kind in ("webcam", "tello")
            t_s = frame.t_s + self._offset_s if arrival else self._video_start_s + frame.t_s
            reading = retimed(reading, t_s)
            with self._lock:
                self._frames.append(reading)
                self._received += 1
                self._worker_stats = message[2]
                self._size = (frame.width_px, frame.height_px)
        elif kind == "preview":
            self._preview = (message[1], message[2])  # one reference, replaced whole: no lock needed
        elif kind == "stats":
            with self._lock:
                self._worker_stats = message[1]
        elif kind == "end":
            with self._lock:
                self._worker_stats = message[1]
                self._done = True
        elif kind == "warning":
            warn_on_stderr(str(message[1]))
        elif kind == "error":
            self._fail(str(message[1]))
