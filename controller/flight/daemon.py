"""The headless daemon: the one flight loop. It wires a source, the flight controller and a backend.

``handpilot run`` (a hand) and ``handpilot fly`` (a saved plan) both fly through ``run_daemon``: each
tick reads the newest hand reading and telemetry (neither blocks), lets the FlightController decide,
carries out its one command, tells the controller what the backend really sent, and writes one
flight-log line. Every figure a run reports (timing, tracking error, frame age) is measured here, on
the loop that flies. Signals only set a counter (see ``signals``): any stop signal lands and ends the
run, only a deliberate double Ctrl-C stops the motors. A watchdog thread lands the drone if the loop
itself stops ticking while airborne (see ``watchdog``). The backend is a context manager: whatever
escapes the loop, leaving it closes the link, which lands a drone that is still airborne.
"""

from __future__ import annotations

import collections
import contextlib
import gc
import io
import logging
import math
import os
import queue
import sys
import threading
from collections.abc import Callable
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Protocol, TextIO

import numpy as np

from controller.backends.base import Backend
from controller.backends.errors import BackendResult
from controller.backends.registry import scheme_of
from controller.clock import Clock, FakeClock
from controller.errors import HandpilotError, discard_unwritten, output_error
from controller.flight.after_tick import AfterTick, collect_garbage_due, collector_off_the_tick, off_tick_jobs
from controller.flight.controller import (
    Action,
    DroneCommand,
    FlightController,
    GestureSource,
    InlineExecutor,
    TickOutput,
)
from controller.flight.flight_score import FlightScore, FlownPath, TrackingRecorder, score_flight
from controller.flight.signals import InterruptCounter
from controller.flight.ticker import Tick, Ticker, TickStats
from controller.flight.watchdog import LoopWatchdog, TickStall
from controller.messages import (
    FlightPhase,
    FlightPlan,
    FloatArray,
    HandFrame,
    HandReading,
    Telemetry,
    Vector3,
    VelocitySetpoint,
)
from controller.perception.camera import CameraModel
from controller.perception.feed import HandFeed
from controller.perception.recording import RecordingWriter, open_recording, recording_file
from controller.profile import Profile
from controller.report.flightlog import FlightLogWriter
from controller.report.run_report import PROFILE_NAME, beside, save_run_profile
from controller.scheduling import cpus_awake, freeze_the_heap, prompt_gil_handover, started
from controller.scheduling import realtime_priority as realtime_priority_of_loop
from controller.states import TAKEOFF_REFUSED, TAKEOFF_REFUSED_BATTERY_LOW
from controller.trajectory.smoothing import load_numerics

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_FAILSAFE = 3
LANDED_ON_EVIDENCE = ("command", "drone_auto_land")
EMERGENCY_TAKEN = "motors_stopped"  # emergency_outcome: the backend saw nothing that says the motors still run
EMERGENCY_LANDED = "landed_instead"  # they ran on after it (or nothing heard it): the backend landed the drone


class TickObserver(Protocol):
    """Takes each tick's record, hand reading and plan off the loop without blocking it (controller/view/hub.py)."""

    def offer(self, record: dict[str, Any], hand: HandReading | None, plan: FlightPlan | None) -> None: ...


class TickObservers:
    """Several observers as one (the live view and the RViz view of one run), offered to in order."""

    def __init__(self, *observers: TickObserver) -> None:
        self.observers = observers

    def offer(self, record: dict[str, Any], hand: HandReading | None, plan: FlightPlan | None) -> None:
        for observer in self.observers:
            observer.offer(record, hand, plan)


@dataclass(slots=True)
class RunSummary:
    """The figures of one run; ``as_json`` gives the ``--json-summary`` line."""

    ticks: int = 0
    overruns: int = 0
    period_jitter_p99_ms: float = 0.0
    tick_compute_p99_ms: float = 0.0
    states_visited: list[str] = field(default_factory=list)
    landed: bool = True  # never after an emergency stop the motors took: the drone fell
    emergency_stop: bool = False  # a motor stop was sent in the air (a deliberate double Ctrl-C, a failsafe)
    emergency_height_m: float | None = None  # the height the drone last reported when it was
    # motors_stopped | landed_instead (the backend saw the motors still run, or nothing heard it); None: no emergency
    emergency_outcome: str | None = None
    landing_confirmed: bool = True  # the drone itself reported the ground (False: assumed after land_timeout_s)
    # command | drone_auto_land | emergency | unknown (no telemetry after the land); None: never flew
    landed_by: str | None = None
    took_off: bool = False  # telemetry showed the drone off the ground (False: it never flew)
    connected: bool = False  # the backend connected (False: a failed connect, or a run ended before it: nothing sent)
    exit_reason: str = ""
    exit_code: int = EXIT_OK
    failsafe_reason: str = ""
    duration_s: float = 0.0
    feed: dict[str, float | int] = field(default_factory=dict)
    source_error: str | None = None  # why the hand source ended early (camera gone, unreadable file)
    realtime_priority: int = 0  # the loop's SCHED_FIFO priority while it ran (0: normal priority)
    cpus_awake: bool = False  # idle CPUs polled instead of halting while the loop ran (control.keep_cpus_awake)
    flight_log: str | None = None  # where the tick records went
    flight_log_records: int = 0  # how many were written there (the run's "wrote" line names a log only with some)
    recording: str | None = None  # where --record wrote the hand frames (None: not asked, no frame came, not finished)
    removed: list[str] = field(default_factory=list)  # records the run made and wrote nothing to, removed at its end
    flight_picture: str | None = None  # the plans and flown paths drawn after the run (None: nothing flew)
    identified: dict[str, float | str | None] | None = None  # the drone's response and drift (None: never flew)
    report: str | None = None  # the post-flight HTML report (controller/report/run_report.py)
    frame_age_p99_ms: float | None = None  # the hand frame each tick acted on, capture to command
    flown: FlownPath | None = None  # every tick tracked against a plan (None: no plan was tracked)
    plans_flown: list[FlightPlan] = field(default_factory=list)  # every plan that went to executing, in order
    plans: list[str] = field(default_factory=list)  # where they were saved (``handpilot run``: beside the log)
    score: FlightScore | None = None  # truth against plan over every plan flown (None: nothing tracked)
    signals: list[str] = field(default_factory=list)  # stop signals received, in order (SIGINT, SIGTERM, ...)
    watchdog_landings: int = 0  # landings sent by the watchdog because the loop stopped ticking aloft
    error: str | None = None  # why the run could not start, or the records it could not write (with hints); None: ran
    timing: TickStats = field(default_factory=TickStats)  # every tick's lateness and compute time

    @property
    def tracking_rmse_m(self) -> float | None:
        """Truth against plan, over every plan flown (None without a plan tracked or without truth)."""
        if self.score is None or not math.isfinite(self.score.tracking_rmse_m):
            return None
        return self.score.tracking_rmse_m

    def as_json(self) -> dict[str, Any]:
        return {
            "ticks": self.ticks,
            "overruns": self.overruns,
            "period_jitter_p99_ms": round(self.period_jitter_p99_ms, 3),
            "tick_compute_p99_ms": round(self.tick_compute_p99_ms, 3),
            "states_visited": self.states_visited,
            "landed": self.landed,
            "landing_confirmed": self.landing_confirmed,
            "emergency_stop": self.emergency_stop,
            "emergency_height_m": self.emergency_height_m,
            "emergency_outcome": self.emergency_outcome,
            "landed_by": self.landed_by,
            "took_off": self.took_off,
            "connected": self.connected,
            "exit_reason": self.exit_reason,
            "exit_code": self.exit_code,
            "failsafe_reason": self.failsafe_reason,
            "duration_s": round(self.duration_s, 3),
            "feed": {k: (v if math.isfinite(v) else None) for k, v in self.feed.items()},
            "source_error": self.source_error,
            "realtime_priority": self.realtime_priority,
            "cpus_awake": self.cpus_awake,
            "flight_log": self.flight_log,
            "recording": self.recording,
            "removed": self.removed,
            "flight_picture": self.flight_picture,
            "report": self.report,
            "plans": self.plans,
            "tracking_rmse_m": None if self.tracking_rmse_m is None else round(self.tracking_rmse_m, 4),
            "frame_age_p99_ms": None if self.frame_age_p99_ms is None else round(self.frame_age_p99_ms, 3),
            "signals": self.signals,
            "watchdog_landings": self.watchdog_landings,
            "error": self.error,
            "identified": self.identified,
        }


def identified_json(out: TickOutput) -> dict[str, float | str | None] | None:
    """``identified`` in the flight log and the summaries, as the tick ``out`` left it: the drone's response as flown
    (``PlantModel.as_json``) and, added, ``drift_std_mps``: the drift's std the estimate believes (the one filter's
    own; learnt: the posterior mean), and ``fit_velocity_gain``: the identifier's latest fit's gain, which the flown
    ``velocity_gain`` moves towards at a bounded rate (None before the first fit; the weak-response guard's reason
    names both). None before any plan flew."""
    if out.identified is None:
        return None
    fit = None if out.fit_velocity_gain is None else round(out.fit_velocity_gain, 4)
    return {**out.identified.as_json(), "drift_std_mps": out.drift_std_mps, "fit_velocity_gain": fit}


def tick_record(
    out: TickOutput, index: int, telemetry: Telemetry | None, truth: Any = None, skipped: int = 0
) -> dict[str, Any]:
    """One flight-log line for a tick (``skipped``: periods lost to an overrun just before it)."""
    r = out.reading
    sp = out.command.setpoint
    return {
        "tick": index,
        "skipped": skipped,
        "t_s": out.t_s,
        "state": out.state,
        "gesture": {
            "pose": r.pose.value,
            "confidence": round(r.confidence, 4),
            "held": r.held_pose.value,
            "command": None if r.command is None else r.command.value,
            "started": r.command_started,
        },
        "action": out.command.action.value,
        "setpoint": None
        if sp is None
        else {
            "right_mps": sp.right_mps,
            "forward_mps": sp.forward_mps,
            "up_mps": sp.up_mps,
            "yaw_rate_dps": sp.yaw_rate_dps,
        },
        "telemetry": None
        if telemetry is None
        else {
            "t_s": telemetry.t_s,
            "phase": telemetry.phase.value,
            "velocity_mps": list(telemetry.velocity_mps),
            "height_m": telemetry.height_m,
            "battery_pct": telemetry.battery_pct,
            "yaw_deg": telemetry.yaw_deg,
        },
        "frame_age_ms": None if out.frame_age_s is None else round(1e3 * out.frame_age_s, 3),
        "estimate_m": None if out.estimate_m is None else [float(x) for x in out.estimate_m],
        "reference_m": None if out.reference_m is None else [float(x) for x in out.reference_m],
        "truth_m": None if truth is None else [float(x) for x in truth],
        "identified": identified_json(out),
        "safety": {"level": out.verdict.level.name.lower(), "reasons": list(out.verdict.reasons)},
        "transitions": [
            {"event": t.event, "from": t.source, "to": t.target, "cause": t.cause} for t in out.transitions
        ],
        "messages": list(out.messages),
    }


class StatusLine:
    """A one-line live status on a terminal (state, pose, battery, loop rate) and the run's messages; silent elsewhere.

    Its callers never write: ``show`` and ``show_message`` only post to the line's own writer thread, so a terminal
    that stops reading (paused by Ctrl-S, in a copy mode) or a stderr pipe nobody reads blocks that thread, never the
    loop. While it is blocked the live line is replaced by the newest and up to MAX_PENDING_MESSAGES messages wait,
    the oldest dropped beyond that and counted in one line once the terminal reads again. ``close`` hands over what
    it can within CLOSE_TIMEOUT_S; once the writer is done, messages are written on the caller's thread (the run's
    end: the drone is down), in order after the rest.
    """

    MAX_PENDING_MESSAGES = 100
    CLOSE_TIMEOUT_S = 0.5

    def __init__(self, stream: TextIO, enabled: bool | None = None) -> None:
        self.stream = stream
        self.enabled = stream.isatty() if enabled is None else enabled
        self._last_s = -1.0
        self._gone = False  # the terminal went away (SIGHUP, a closed pipe): the run goes on without it
        self._lock = threading.Lock()  # over what waits for the writer, and its state
        self._messages: collections.deque[str] = collections.deque()
        self._dropped = 0  # messages dropped since the writer last took them
        self._live: str | None = None  # the newest live line not written yet
        self._drawn = False  # a live line was shown: ``close`` ends it
        self._woken = False  # a wake-up is in ``_wake`` (one at most)
        self._closed = False
        self._writer_done = False
        self._wake: queue.SimpleQueue[None] = queue.SimpleQueue()
        # Started here, before any loop: no thread starts on a tick (docs/realtime.md).
        self._writer = threading.Thread(target=self._write_posted, name="status-line", daemon=True)
        self._writer.start()

    def show(self, out: TickOutput, telemetry: Telemetry | None, rate_hz: float) -> None:
        for message in out.messages:
            self._post(self._line(message))
        if not self.enabled or out.t_s - self._last_s < 0.2:
            return
        self._last_s = out.t_s
        battery = "--" if telemetry is None else f"{telemetry.battery_pct:.0f}%"
        phase = "--" if telemetry is None else telemetry.phase.value
        live = (
            f"\r{out.state:<10} pose {out.reading.pose.value:<11} held {out.reading.held_pose.value:<11} "
            f"drone {phase:<10} battery {battery:>4}  {rate_hz:4.1f} Hz \x1b[K"
        )
        self._drawn = True
        with self._lock:
            self._live = live  # only the newest matters
            self._wake_writer()

    def show_message(self, text: str) -> None:
        self._post(self._line(text))

    def route_stderr(self) -> Callable[[], None]:
        """While a run flies, make this line's writer the only thread that writes to standard error; returns what
        undoes it. Every other write (``warn_on_stderr``, ``print(file=sys.stderr)``, ``warnings``, a thread's
        traceback, a logging handler on stderr such as djitellopy's, made before or during the run) becomes a
        message of the line. A terminal that stops reading then blocks the writer alone: before, it blocked the
        thread that wrote, and with the writer stuck in a write every other writer waited for the stream's lock
        (djitellopy's state thread, logging a garbage packet, stopped: telemetry lost, the landing unconfirmed).
        Nothing is routed when the line writes elsewhere than to ``sys.stderr`` (a test's own stream)."""
        real = sys.stderr
        if self.stream is not real:
            return lambda: None
        routed = _StderrAsMessages(self, real)
        sys.stderr = routed
        _point_stderr_handlers(real, routed)

        def restore() -> None:
            if sys.stderr is routed:
                sys.stderr = real
            _point_stderr_handlers(routed, real)  # (djitellopy's handler, made during the run, too)
            routed.end()

        return restore

    def close(self) -> None:
        """End the live line and let the writer finish what waits, for at most CLOSE_TIMEOUT_S (never hangs)."""
        with self._lock:
            if self._drawn and not self._writer_done:  # the newest live line, ended: after what came before it
                self._queue((self._live or "") + "\n")
                self._live, self._drawn = None, False
            self._closed = True
            self._wake_writer()
        self._writer.join(self.CLOSE_TIMEOUT_S)

    def _line(self, text: str) -> str:
        return ("\r\x1b[K" if self.enabled else "") + text + "\n"

    def _post(self, text: str) -> None:
        """Queue ``text`` for the writer (never blocks); written here once the writer is done (after ``close``)."""
        with self._lock:
            now = self._writer_done
            if not now:
                self._queue(text)
                self._wake_writer()
        if now:
            self._write(text)

    def _queue(self, text: str) -> None:
        """With the lock held: ``text`` waits for the writer; beyond MAX_PENDING_MESSAGES the oldest is dropped."""
        if len(self._messages) >= self.MAX_PENDING_MESSAGES:
            self._messages.popleft()
            self._dropped += 1
        self._messages.append(text)

    def _wake_writer(self) -> None:
        """With the lock held: one wake-up waits for the writer, however many posts came."""
        if not self._woken:
            self._woken = True
            self._wake.put(None)

    def _write_posted(self) -> None:
        """The writer thread: what was posted, in order, then the newest live line; until closed and drained."""
        while True:
            self._wake.get()
            while True:
                with self._lock:
                    self._woken = False
                    messages, dropped, live = list(self._messages), self._dropped, self._live
                    self._messages.clear()
                    self._dropped, self._live = 0, None
                    if not messages and live is None and self._closed:
                        self._writer_done = True
                        return
                if not messages and live is None:
                    break
                if dropped:
                    self._write(self._line(f"({dropped} messages dropped: the terminal was not reading)"))
                for text in messages:
                    self._write(text)
                if live is not None:
                    self._write(live)

    def _write(self, text: str) -> None:
        """Write and flush; a terminal that is gone (EIO after a hangup, a closed pipe) silences the line."""
        if self._gone:
            return
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):
            self._gone = True


class _StderrAsMessages(io.TextIOBase):
    """``sys.stderr`` while a run flies: each whole line written becomes a status-line message (queued, never
    blocking); what it is asked about (``fileno``, ``isatty``, ``encoding``) is the real stream's."""

    def __init__(self, status: StatusLine, real: TextIO) -> None:
        super().__init__()
        self._status = status
        self._real = real
        self._partial = ""
        self._lock = threading.Lock()  # writers on several threads: whole lines, never halves of two

    def write(self, text: str) -> int:
        with self._lock:
            *lines, self._partial = (self._partial + text).split("\n")
        for line in lines:
            self._status.show_message(line)
        return len(text)

    def end(self) -> None:
        """The run is over: a line left without its newline is said too."""
        with self._lock:
            partial, self._partial = self._partial, ""
        if partial:
            self._status.show_message(partial)

    def writable(self) -> bool:
        return True

    def fileno(self) -> int:
        return self._real.fileno()

    def isatty(self) -> bool:
        return self._real.isatty()

    @property
    def encoding(self) -> str:  # type: ignore[override]  # (io.TextIOBase's is None: a stand-in has the real one's)
        return self._real.encoding


def _point_stderr_handlers(before: object, after: io.TextIOBase | TextIO) -> None:
    """Every logging handler that writes to ``before`` writes to ``after`` instead (set as is: ``setStream`` would
    flush the old stream, which may be the one that does not take a write)."""
    loggers = [logging.getLogger(), *logging.Logger.manager.loggerDict.values()]
    for logger in loggers:
        for handler in getattr(logger, "handlers", ()):
            if isinstance(handler, logging.StreamHandler) and handler.stream is before:
                handler.stream = after


def execute(backend: Backend, command: DroneCommand) -> VelocitySetpoint | None:
    """Carry out the tick's one command; returns the velocity the backend really sent (None: no velocity)."""
    if command.action is Action.VELOCITY and command.setpoint is not None:
        return backend.send_velocity(command.setpoint)
    if command.action is Action.TAKEOFF:
        backend.takeoff()
    elif command.action is Action.LAND:
        backend.land()
    elif command.action is Action.EMERGENCY:
        backend.emergency()
    return None


def run_daemon(
    profile: Profile,
    feed: HandFeed,
    backend: Backend,
    clock: Clock,
    *,
    log_dir: Path | None = None,
    replace_log: bool = False,
    record_path: Path | None = None,
    interrupts: InterruptCounter | None = None,
    status: StatusLine | None = None,
    max_duration_s: float | None = None,
    gestures: GestureSource | None = None,
    realtime_priority: int = 0,
    observer: TickObserver | None = None,
    saved_plan: FlightPlan | None = None,
    tracker_kind: str | None = None,
    planner: Executor | None = None,
    watchdog_timeout_s: float | None = None,
    stall: TickStall | None = None,
    summary: RunSummary | None = None,
    on_connected: Callable[[], None] | None = None,
) -> RunSummary:
    """Fly until the run is over; returns the summary (never raises for a failsafe).

    ``saved_plan`` flies that plan (``handpilot fly``) instead of waiting for one drawn by hand.
    ``realtime_priority`` > 0 runs the loop's thread at that SCHED_FIFO priority (real clock only:
    on a simulated clock the loop never sleeps and would starve the core). ``observer`` (the live view)
    is handed each tick's flight-log record once the tick's command is out. Plans are made off the
    loop's thread (``planner``; by default a worker thread, or inline on a simulated clock so that
    a replay stays exact), and so is what each tick leaves once its command is out: the plant
    identification's fit, the tracking sample, the flight log's line, the view's update (``AfterTick``,
    handed over as the tick ends; inline on a simulated clock). ``watchdog_timeout_s`` starts the loop watchdog
    (real clock only, for the same reason as the priority: a simulated drone waits for its loop). ``stall`` is the
    test hook that blocks one tick. ``summary`` is filled in even when an exception ends the run (the caller still
    reports where the drone is). ``on_connected`` runs once the backend is connected, before the feed starts.
    ``replace_log``: a flight log in ``log_dir`` that holds data is written over (the demo's own), not refused.
    """
    counter = interrupts or InterruptCounter()
    own_planner = planner is None
    planner = planner or (
        InlineExecutor()
        if isinstance(clock, FakeClock)
        else started(ThreadPoolExecutor(1, thread_name_prefix="planner"))
    )
    off_tick = None if isinstance(clock, FakeClock) else off_tick_jobs(realtime_priority)
    controller = FlightController(
        profile,
        gestures,
        saved_plan=saved_plan,
        planner=planner,
        identification=off_tick,
        tracker_kind=tracker_kind,
    )
    log = FlightLogWriter(log_dir, replace_log) if log_dir is not None else None
    # Taken now, as the log is, not at the first frame (where its header is written): a bad --record, or one another
    # run holds, stops the run before it connects.
    record_path = recording_file(record_path) if record_path is not None else None
    record_made = record_path is not None and not os.path.lexists(record_path)  # (an empty file there is the user's)
    try:
        record_file = open_recording(record_path) if record_path is not None else None
    except HandpilotError:
        if log is not None:
            log.close()
        raise
    if log is not None:  # once the log is this run's: `handpilot report` draws it in the volume and limits flown
        save_run_profile(log.path, profile)
    status = status or StatusLine(sys.stderr, enabled=False)
    books = TickBooks(log, observer, off_tick, getattr(backend, "truth", None), status.show_message)
    recording = (
        None
        if record_path is None
        else FrameRecording(record_path, record_file, profile, off_tick, books.fail, made=record_made)
    )
    summary = summary or RunSummary()
    summary.flight_log = None if log is None else str(log.path)
    watchdog = (
        None
        if watchdog_timeout_s is None
        else LoopWatchdog(
            backend, watchdog_timeout_s, on_fire=lambda reason: status.show_message(f"FAILSAFE: {reason}")
        )
    )
    visited: list[str] = [controller.machine.state_id]
    source_error_said = False  # the source's error is said on the tick it ends the source, once
    start_s = clock.now_s()
    feed_ready_s: float | None = None  # --max-duration-s counts from here: a camera and a model can take seconds
    airborne = False
    loop_priority = contextlib.ExitStack()
    # The planner's scipy loads while the backend connects and the feed starts, and is in before the freeze.
    numerics = threading.Thread(target=load_numerics, name="load-numerics", daemon=True)
    numerics.start()
    restore_stderr = status.route_stderr()  # from here to the end the line's writer alone writes to stderr
    try:
        counter.stage = f"connecting to {backend.uri}"
        if status is not None and scheme_of(backend.uri) != "sim":  # a drone may take seconds to answer, or none
            status.show_message(f"connecting to {backend.uri} ...")
        with backend:  # connects; leaving closes the link, which lands a drone still in the air
            summary.connected = True
            try:
                if on_connected is not None:  # e.g. the Tello's ``streamon`` before its camera's feed starts
                    on_connected()
                counter.stage = "starting the hand feed"
                feed.start(off_tick)  # a replay stamps its frames there, once placed by the first read
                # Everything alive now (libraries, models, a replay's frames) moves out of the collector's
                # reach: a full collection over it would stall one tick by several milliseconds.
                numerics.join()
                freeze_the_heap()
                refused = loop_priority.enter_context(realtime_priority_of_loop(realtime_priority))
                awake_refused = ""
                if off_tick is not None:  # the real clock: timing matters
                    loop_priority.enter_context(prompt_gil_handover())
                    loop_priority.enter_context(collector_off_the_tick())
                    awake_refused = loop_priority.enter_context(cpus_awake(profile.control.keep_cpus_awake))
                    summary.cpus_awake = profile.control.keep_cpus_awake and not awake_refused
                summary.realtime_priority = 0 if refused else realtime_priority
                for reason in (refused, awake_refused):
                    if reason:
                        status.show_message(reason)
                ticker = Ticker(clock, profile.control.rate_hz)
                counter.loop_started()
                if watchdog is not None:
                    watchdog.start()
                out: TickOutput | None = None  # the latest tick's
                while True:
                    tick = ticker.next()
                    now_s = tick.deadline_s  # the tick's logical time: replays stay exact
                    hand = feed.latest(now_s)
                    source_finished = feed.finished
                    if source_finished and not source_error_said and feed.error:  # said now, in the air too
                        source_error_said = True
                        status.show_message(f"source: {feed.error}")
                    if recording is not None:
                        recording.take(feed, now_s)
                    telemetry = backend.telemetry()
                    for reason in watchdog.take_fired() if watchdog is not None else ():
                        summary.watchdog_landings += 1
                        controller.trip_between_ticks(reason)
                    out = controller.tick(
                        now_s, hand, telemetry, interrupts=counter.count, source_finished=source_finished
                    )
                    sent: VelocitySetpoint | None = None
                    if out.command.action is not Action.NONE:  # (most ticks on the ground send nothing)
                        try:
                            sent = execute(backend, out.command)
                        except HandpilotError as exc:
                            controller.backend_failed(out.command.action, exc)  # reported with the next tick
                        controller.command_sent(now_s, out.command, sent)
                    if out.command.action is Action.EMERGENCY and not summary.emergency_stop:
                        summary.emergency_stop = True
                        summary.emergency_height_m = None if telemetry is None else round(telemetry.height_m, 3)
                    airborne = not out.on_ground  # (a failed command changes nothing it reads)
                    if watchdog is not None:
                        watchdog.beat(airborne or out.command.action is Action.TAKEOFF)
                    if stall is not None:
                        stall.maybe_block(out.state, telemetry is not None and telemetry.phase is FlightPhase.FLYING)
                    if out.transitions:
                        visited.extend(t.target for t in out.transitions if t.target not in visited)
                    books.keep(_TickFacts(out, tick, telemetry, sent, hand, controller.plan, source_finished))
                    if out.messages or status.enabled:  # (else the status line has nothing to do)
                        status.show(out, telemetry, 1.0 / ticker.period_s)
                    if off_tick is not None:
                        off_tick.post(collect_garbage_due)
                        off_tick.end_tick()
                    summary.ticks += 1
                    if out.finished:
                        summary.exit_reason = out.exit_reason
                        break
                    if feed_ready_s is None and feed.ready:
                        feed_ready_s = now_s
                    if (
                        max_duration_s is not None
                        and feed_ready_s is not None
                        and now_s - feed_ready_s > max_duration_s
                        and not airborne
                    ):
                        summary.exit_reason = f"stopped after {max_duration_s:g} s"
                        break
                summary.timing = ticker.stats
                summary.overruns = ticker.stats.overruns
                summary.period_jitter_p99_ms = ticker.stats.period_jitter_p99_ms()
                summary.tick_compute_p99_ms = ticker.stats.tick_compute_p99_ms()
                summary.failsafe_reason = controller.failsafe_reason
                refusal = backend.takeoff_refusal()  # the drone's own battery minimum ends it as ours would
                if summary.exit_reason == TAKEOFF_REFUSED and refusal and refusal.result is BackendResult.LOW_BATTERY:
                    summary.exit_reason = TAKEOFF_REFUSED_BATTERY_LOW
                summary.identified = None if out is None else identified_json(out)  # as the last tick left it
                if summary.exit_reason == "failsafe":
                    summary.exit_code = EXIT_FAILSAFE
                elif summary.exit_reason == "emergency" or summary.exit_reason.startswith(TAKEOFF_REFUSED):
                    summary.exit_code = EXIT_FAILURE  # motors stopped in the air, or the saved plan never flew
            except BaseException:
                if not summary.emergency_stop:  # land first: the clean-up below (the feed, the recording) takes seconds
                    _land_now(backend, status)
                raise
            finally:
                summary.plans_flown = list(controller.plans_flown)  # kept however the loop ended (saved beside the log)
                if watchdog is not None:
                    watchdog.stop()  # from here leaving ``with backend`` lands whatever is still airborne
                loop_priority.close()
                gc.unfreeze()
                feed.stop()
                if recording is not None:  # frames that came in after the last tick are recorded too
                    recording.take(feed, clock.now_s())
                final = backend.telemetry()
                summary.landed = controller.on_ground(clock.now_s(), final)  # (an emergency's outcome: below)
                summary.landing_confirmed = final is None or not final.airborne
    finally:
        try:  # the rest may fail (a log that cannot close): stderr is given back and the line closed whatever
            summary.signals = list(counter.received)
            if own_planner:
                planner.shutdown(wait=False, cancel_futures=True)
            if recording is not None:  # the worker's last job, after every frame handed over: never under a write
                recording.close_after_writes()
            if off_tick is not None:
                books.failures.extend(_drained(off_tick, recording, log))
            # Landed only on evidence: after the link closed (a land owed went out), the backend says who
            # brought the drone down, from a state that showed the ground; None: it never flew.
            summary.landed_by = backend.landed_by
            if summary.landed_by is not None:
                summary.landed = summary.landed_by in LANDED_ON_EVIDENCE
            if summary.emergency_stop:  # known once the link closed: a Tello judges its emergency from later state
                landed_instead = backend.emergency_landed_instead
                summary.emergency_outcome = EMERGENCY_LANDED if landed_instead else EMERGENCY_TAKEN
                if not landed_instead:  # the motors were cut: the drone fell, it did not land
                    summary.landed = summary.landing_confirmed = False
                elif summary.landed_by is not None:  # landed as any other landing: confirmed on the witness's evidence
                    summary.landing_confirmed = summary.landed
            if recording is not None and recording.closed:  # (closed after every frame handed over was written)
                summary.recording = str(recording.path)
            elif recording is not None and recording.removed:  # no frame came: no 0-byte recording is left behind
                summary.removed.append(str(recording.path))
            if log is not None:
                summary.flight_log_records = log.records_written
                # no tick ran (a failed connect): the log goes, and the profile saved with it
                if log.close_or_discard():
                    summary.removed.append(str(log.path))
                    summary.flight_log = None
                    with contextlib.suppress(OSError):
                        beside(log.path, PROFILE_NAME).unlink(missing_ok=True)
        finally:
            restore_stderr()
            status.close()
    if books.failures:  # the flight went on (a record is no reason to crash a flying loop); the run says so now
        summary.error = "\n".join(str(failure) for failure in books.failures)
        if summary.exit_code == EXIT_OK:
            summary.exit_code = EXIT_FAILURE
    summary.states_visited = visited
    summary.took_off = controller.took_off
    summary.duration_s = clock.now_s() - start_s
    summary.feed = feed.stats()
    summary.flown = books.tracking.path()
    summary.score = None if summary.flown is None else score_flight(summary.flown, profile)
    frame_ages_s = books.frame_ages_s
    summary.frame_age_p99_ms = 1e3 * float(np.percentile(frame_ages_s, 99)) if frame_ages_s else None
    if feed.error:
        summary.source_error = feed.error
        if not source_error_said:
            status.show_message(f"source: {feed.error}")
        if summary.exit_code == EXIT_OK and visited == [visited[0]]:
            summary.exit_code = EXIT_FAILURE  # nothing happened because the source failed
            summary.exit_reason = "source failed"
    if summary.exit_code == EXIT_FAILSAFE and not summary.landed:
        summary.exit_code = EXIT_FAILURE
    return summary


def _land_now(backend: Backend, status: StatusLine) -> None:
    """Land (a hover rc first) as an exception leaves the loop: a drone in the air must not fly its last rc through
    the clean-up. Safe on the ground (``land`` is ignored there); a failure is said and the exception goes on."""
    try:
        backend.land()
    except Exception as exc:  # the loop's own exception is the one to raise; ``with backend`` still lands on close
        status.show_message(f"FAILSAFE: land after the loop's error failed: {exc}")


@dataclass(frozen=True, slots=True)
class _TickFacts:
    """What one tick did, as the books keep it once its command is out."""

    out: TickOutput
    tick: Tick
    telemetry: Telemetry | None
    sent: VelocitySetpoint | None
    hand: HandReading | None
    plan: FlightPlan | None
    source_finished: bool


Truth = FloatArray | Vector3  # a backend's true position or velocity: the simulator's plain floats, ROS's arrays


DRAIN_TIMEOUT_S = 10.0  # the end of a run waits this long for the off-tick worker's records (a stalled disk)


def _drained(
    off_tick: AfterTick, recording: FrameRecording | None, log: FlightLogWriter | None
) -> list[HandpilotError]:
    """Wait for the worker to write what it was handed (the flight log's lines, the recording's frames, its close)
    and stop it: what could not be written, as the run's failures (a job failing in this last drain included)."""
    failures: list[HandpilotError] = []
    try:
        off_tick.drain(timeout_s=DRAIN_TIMEOUT_S)
    except TimeoutError:  # (``unfinished`` counts the drain's own marker too)
        records = " and ".join(str(r.path) for r in (log, recording) if r is not None) or "the run's records"
        failures.append(
            HandpilotError(
                f"{records}: the disk did not answer in {DRAIN_TIMEOUT_S:g} s at the end of the run, "
                f"{off_tick.unfinished - 1} queued jobs not run (the last lines and frames are lost; the recording "
                "is not complete)",
                "check the disk (a network or USB drive that stalls, a full journal) and record to a local one",
            )
        )
    failure = off_tick.take_failure()
    if failure is not None:
        failures.append(
            failure
            if isinstance(failure, HandpilotError)
            else HandpilotError(
                f"a record could not be written at the end of the run ({type(failure).__name__}: {failure})"
            )
        )
    off_tick.shutdown(wait=False, drop=True)
    return failures


class TickBooks:
    """What each tick leaves on record: its tracking sample, its frame's age, its flight-log line and the
    live view's update, kept on ``worker`` in tick order once the tick is over (at once without one).

    A job that failed there is raised on the loop as the next tick ends (``AfterTick.post``), as it would have been
    on the tick itself; but a flight log that cannot be written (its disk full) ends the log, not the flight: the
    loop flies and lands as it would, and ``failures`` says why the log stops where it does (ending the loop in the
    air had left the drone to the link's close, its landing unwatched). Public for the instrument that times
    ``keep`` as one of a tick's stages (tools/bench/tick_events.py).
    """

    def __init__(
        self,
        log: FlightLogWriter | None,
        observer: TickObserver | None,
        worker: AfterTick | None,
        read_truth: Callable[[], tuple[Truth, Truth] | None] | None,
        show: Callable[[str], None],
    ) -> None:
        """``show``: the status line's, to say at once that a record stopped (the flight goes on)."""
        self.tracking = TrackingRecorder()
        self._read_truth = read_truth  # the backend's truth, position and velocity at one instant (None: a real drone)
        self.frame_ages_s: list[float] = []
        self._log = log
        self._observer = observer
        self._worker = worker
        self.failures: list[HandpilotError] = []  # records that could not be written: the flight log, the recording
        self._show = show

    def fail(self, failure: HandpilotError) -> None:
        """A record that cannot be written from here on (each fails once): noted for the summary, and said now."""
        self.failures.append(failure)
        self._show(f"not recorded from here on (the flight goes on; exit 1 after it): {failure}")

    def keep(self, facts: _TickFacts) -> None:
        """Keep this tick's facts, with the backend's truth (a simulator's, for evaluation only; None for a real
        drone) read now, and only when something keeps it: the tracking sample, the log's line, the view."""
        tracking = facts.out.plan_elapsed_s is not None
        keeps_truth = tracking or self._log is not None or self._observer is not None
        pair = self._read_truth() if keeps_truth and self._read_truth is not None else None  # one instant
        truth = None if pair is None else pair[0]
        truth_velocity = None if pair is None or not tracking else pair[1]
        if self._worker is None:
            self._keep(facts, truth, truth_velocity)
        else:
            self._worker.post(self._keep, facts, truth, truth_velocity)

    def _keep(self, facts: _TickFacts, truth: Truth | None, truth_velocity: Truth | None) -> None:
        out = facts.out
        if out.plan_elapsed_s is not None:  # a plan is being tracked: its row
            self.tracking.add(out.plan_elapsed_s, out.reference_m, truth, truth_velocity, out.estimate_m, facts.sent)
        if out.frame_age_s is not None and not facts.source_finished:
            self.frame_ages_s.append(out.frame_age_s)
        if self._log is None and self._observer is None:
            return
        record = tick_record(out, facts.tick.index, facts.telemetry, truth, facts.tick.skipped)
        if self._log is not None:
            try:
                self._log.write(record)
            except OSError as exc:
                self.fail(output_error(self._log.path, exc))
                with contextlib.suppress(OSError):  # (the line it could not write is still in its buffer)
                    self._log.close()
                self._log = None
        if self._observer is not None:
            self._observer.offer(record, facts.hand, facts.plan)


class FrameRecording:
    """``--record``: every frame the feed took in, appended to the recording on ``worker`` (at once without one).

    The loop only takes the new frames from the feed (``take``, a list); the header (the camera and the profile),
    each frame's JSON and the flush run on the off-tick worker with the flight log's line, in the order taken: a
    slow or stalled disk delays the recording, never the tick. A recording that cannot be written (its disk full)
    ends there, told to ``fail``; the flight goes on.
    """

    def __init__(
        self,
        path: Path,
        file: IO[str] | None,
        profile: Profile,
        worker: AfterTick | None,
        fail: Callable[[HandpilotError], None],
        made: bool = False,
    ) -> None:
        """``file``: the recording opened when the run started (its header is written at the first frame); ``made``:
        the run made that file (there was none before it), so one no frame came to is removed at the end."""
        self.path = path
        self._file = file
        self._made = made
        self.removed = False  # closing removed it: the run made it and no frame came
        self.closed = False  # closed holding a header (False: not yet closed, or removed, or never written)
        self._profile = profile
        self._worker = worker
        self._fail = fail
        self._writer: RecordingWriter | None = None  # the worker's, from the first frame on
        self._taken_until_s = float("-inf")  # the loop's: the newest frame handed over
        self._camera_taken = False  # the loop's: the header's camera went with the first frames
        self._ended = False  # set by the worker once the recording could not be written: nothing more taken

    def take(self, feed: HandFeed, now_s: float) -> None:
        """Hand every frame the feed took in since the last call (up to ``now_s``) to the worker to write."""
        if self._ended:
            return
        new_frames = feed.frames_after(self._taken_until_s, now_s)
        if not new_frames:
            return
        self._taken_until_s = new_frames[-1].t_s
        camera = None
        if not self._camera_taken:  # the camera that saw the frames: the feed's, or the profile's for one with none
            camera = feed.camera or CameraModel.from_profile(self._profile.camera)
            self._camera_taken = True
        if self._worker is None:
            self._write(new_frames, camera)
        else:
            self._worker.post(self._write, new_frames, camera)

    def _write(self, new_frames: list[HandFrame], camera: CameraModel | None) -> None:
        if self._ended:
            return
        try:
            if self._writer is None:
                assert camera is not None  # (taken with the first frames)
                self._writer = RecordingWriter(
                    self.path,
                    camera,
                    source=new_frames[0].source,
                    profile=self._profile.model_dump(mode="json"),
                    file=self._file,
                )
            for new_frame in new_frames:
                self._writer.write(new_frame)
        except (OSError, HandpilotError) as exc:  # (HandpilotError: its folder made unwritable since the start)
            self._ended = True
            self._fail(output_error(self.path, exc) if isinstance(exc, OSError) else exc)
            if self._writer is not None:
                with contextlib.suppress(OSError):  # (the line it could not write is still in its buffer)
                    self._writer.close()

    def close_after_writes(self) -> None:
        """Close the recording as the worker's last job, after every frame handed to it (at once without one): never
        under a write still running, and one whose header a slow worker has not yet written is not taken for empty."""
        if self._worker is None:
            self._close()
        else:
            self._worker.post(self._close)

    def _close(self) -> None:
        """Close the recording; ``closed``: it holds a header. One the run made and no frame came to is removed while
        its lock is held (``removed``): no 0-byte recording stays."""
        if self._writer is not None:
            with contextlib.suppress(OSError):  # (closed already when it could not be written)
                self._writer.close()
        elif self._file is not None and self._made:
            self.removed = discard_unwritten(self._file, self.path)
        if self._file is not None:
            with contextlib.suppress(OSError):  # (a header it could not write is still in its buffer)
                self._file.close()
        self.closed = self._writer is not None
