"""The status line never blocks the loop: a terminal paused by Ctrl-S, or a stderr pipe nobody reads, stops only its
writer thread; the run flies on at its rate and lands, and what it said comes out in order once the terminal reads."""

from __future__ import annotations

import io
import logging
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import pytest
from children import reaped
from command_json import last_json
from unread_pipe import full_pipe

from controller.backends.sim import SimBackend
from controller.cli import main
from controller.clock import Clock, FakeClock, MonotonicClock
from controller.errors import warn_on_stderr
from controller.flight.daemon import RunSummary, StatusLine, run_daemon
from controller.perception.replay_feed import ReplayFeed
from controller.profile import load_profile
from controller.report.flightlog import read_flight_log
from controller.trajectory.hand_reader import HandReader

REPO_ROOT = Path(__file__).resolve().parents[2]


class PausedTerminal(io.StringIO):
    """A terminal whose output is paused (Ctrl-S): every write waits until ``resume``; then it keeps what came."""

    def __init__(self) -> None:
        super().__init__()
        self.reading = threading.Event()
        self.writes = 0  # writes begun, the one blocked included

    def isatty(self) -> bool:
        return True

    def write(self, text: str) -> int:
        self.writes += 1
        self.reading.wait()
        return super().write(text)

    def resume(self) -> None:
        self.reading.set()


def _said(terminal: PausedTerminal) -> list[str]:
    """The messages written, in order (the live line's redraws left out)."""
    return re.findall(r"\r\x1b\[K([^\n]*)\n", terminal.getvalue())


def _wait_for(predicate: Callable[[], bool], timeout_s: float = 10.0) -> None:
    deadline_s = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline_s:
        time.sleep(0.01)


def _returns_within(timeout_s: float, job: Callable[[], object]) -> None:
    """Run ``job`` in a thread and fail (not hang) if it has not returned within ``timeout_s``."""
    thread = threading.Thread(target=job, daemon=True)
    thread.start()
    thread.join(timeout_s)
    assert not thread.is_alive(), f"{job} still waits for the paused terminal after {timeout_s} s"


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    out = tmp_path / "short.jsonl"
    argv = ["synth", "--shape", "line", "--script", "full", "--duration-s", "1", "--size-m", "0.2", "--seed", "1"]
    assert main([*argv, "--out", str(out), "--truth", str(tmp_path / "truth.csv")]) == 0
    return out


def _fly_with(
    status: StatusLine, recording: Path, clock: Clock, log_dir: Path, backend: SimBackend | None = None
) -> RunSummary:
    """Fly the recording through the daemon in a thread: a run still going after 90 s has hung on the status line."""
    profile = load_profile(None)
    feed = ReplayFeed(recording, start_s=None, reader=HandReader(profile))
    backend = backend or SimBackend(profile.backend.sim, clock)
    summary = RunSummary()
    real = isinstance(clock, MonotonicClock)
    run = threading.Thread(
        target=run_daemon,
        args=(profile, feed, backend, clock),
        kwargs={
            "log_dir": log_dir,
            "status": status,
            "summary": summary,
            "watchdog_timeout_s": profile.safety.watchdog_timeout_s if real else None,
        },
        daemon=True,
    )
    run.start()
    run.join(90.0)
    assert not run.is_alive(), "the loop hung on a status line nobody reads"
    return summary


def test_that_a_posted_line_never_waits_for_a_paused_terminal_and_comes_out_in_order_when_it_reads() -> None:
    terminal = PausedTerminal()
    status = StatusLine(terminal)
    try:
        _returns_within(1.0, lambda: status.show_message("first"))
        _wait_for(lambda: terminal.writes == 1)  # the writer is stuck in its first write

        def post() -> None:
            for number in range(StatusLine.MAX_PENDING_MESSAGES + 4):  # with the one after the run: 5 too many
                status.show_message(f"message {number}")

        _returns_within(1.0, post)
        assert terminal.writes == 1
        _returns_within(2.0, status.close)  # gives up on the paused terminal: never hangs the exit
        status.show_message("after the run")  # the writer still holds what waits: after it, in order
    finally:
        terminal.resume()
    _wait_for(lambda: "after the run" in _said(terminal))
    kept = [f"message {number}" for number in range(5, StatusLine.MAX_PENDING_MESSAGES + 4)]  # the oldest dropped
    dropped = "(5 messages dropped: the terminal was not reading)"
    assert _said(terminal) == ["first", dropped, *kept, "after the run"]


def test_that_only_the_newest_live_line_waits_for_a_paused_terminal() -> None:
    terminal = PausedTerminal()
    status = StatusLine(terminal)
    reading = SimpleNamespace(pose=SimpleNamespace(value="open"), held_pose=SimpleNamespace(value="open"))

    def show_three() -> None:
        for t_s in (1.0, 2.0, 3.0):
            status.show(SimpleNamespace(messages=(), t_s=t_s, state=f"state{t_s:.0f}", reading=reading), None, 20.0)  # type: ignore[arg-type]
            _wait_for(lambda: terminal.writes == 1)  # the first blocks the writer

    try:
        _returns_within(1.0, show_three)
    finally:
        terminal.resume()
    status.close()
    written = terminal.getvalue()
    assert "state1" in written and "state2" not in written and "state3" in written, written


@pytest.mark.parametrize("clock_kind", ["simulated", "real"])
def test_that_a_run_whose_terminal_stopped_reading_flies_on_and_lands_then_says_it_all_in_order(
    clock_kind: str, recording: Path, tmp_path: Path
) -> None:
    clock: Clock = FakeClock(0.5) if clock_kind == "simulated" else MonotonicClock()
    terminal = PausedTerminal()  # Ctrl-S before the run: every write of the run waits
    status = StatusLine(terminal)
    try:
        summary = _fly_with(status, recording, clock, tmp_path / "log")
        writes_while_paused = terminal.writes
    finally:
        terminal.resume()
    assert writes_while_paused == 1  # the writer waited in its first write all flight: the terminal never read
    assert summary.exit_reason == "flight complete" and summary.landed and summary.took_off, summary
    assert "executing" in summary.states_visited and "landing" in summary.states_visited
    if clock_kind == "real":  # at its rate: a tick blocked in a write would have stopped it at the first
        assert summary.ticks >= 0.8 * 20.0 * summary.duration_s - 2, (summary.ticks, summary.duration_s)
        assert summary.watchdog_landings == 0
    status.show_message("done")
    _wait_for(lambda: "done" in _said(terminal))
    messages = [m for record in read_flight_log(tmp_path / "log" / "flight.jsonl") for m in record["messages"]]
    assert messages and len(messages) < StatusLine.MAX_PENDING_MESSAGES  # (none dropped: each one is there)
    assert _said(terminal) == [*messages, "done"]
    assert terminal.getvalue().endswith(" Hz \x1b[K\n\r\x1b[Kdone\n")  # the last live line ended, then the rest


class _TakeoffWarns(SimBackend):
    """A simulated drone whose takeoff makes the loop's thread write to standard error three ways: a handpilot
    warning, a plain print and a logging handler made before the run (djitellopy's kind, on its own threads)."""

    def __init__(self, clock: Clock, logger: logging.Logger) -> None:
        super().__init__(load_profile(None).backend.sim, clock)
        self._logger = logger

    def takeoff(self) -> None:
        warn_on_stderr("a warning while taking off")
        print("a print while taking off", file=sys.stderr)
        self._logger.error("a logged error while taking off")
        super().takeoff()


def test_that_a_write_to_stderr_while_flying_never_waits_for_a_terminal_that_stopped_reading(
    recording: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The status line's writer, stuck in a write to a paused terminal, held the stream: any other write to stderr
    from the loop (a warning, a print, a logging handler) waited behind it, and the loop stopped in the air. Now
    every such write while the run flies is a message of the line: the run flies and lands, and each comes out in
    order once the terminal reads (test fails before: the loop hung at the takeoff)."""
    terminal = PausedTerminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    logger = logging.getLogger("handpilot-test-stderr")
    handler = logging.StreamHandler(sys.stderr)  # made before the run, on the stream the terminal stops reading
    logger.addHandler(handler)
    monkeypatch.setattr(logger, "propagate", False)
    clock = FakeClock(0.5)
    status = StatusLine(sys.stderr)
    try:
        summary = _fly_with(status, recording, clock, tmp_path / "log", _TakeoffWarns(clock, logger))
        assert terminal.writes == 1  # the writer waited in its first write all flight
    finally:
        terminal.resume()
        logger.removeHandler(handler)
    assert summary.exit_reason == "flight complete" and summary.landed and summary.took_off, summary
    assert sys.stderr is terminal and handler.stream is terminal  # given back once the run is over
    status.show_message("done")
    _wait_for(lambda: "done" in _said(terminal))
    said = _said(terminal)
    routed = ["handpilot: warning: a warning while taking off", "a print while taking off",
              "a logged error while taking off"]  # fmt: skip
    assert [line for line in said if "taking off" in line] == routed, said


def _landed_after_flying(log: Path) -> bool:
    phases = [r["telemetry"]["phase"] for r in read_flight_log(log, warn=lambda _: None) if r.get("telemetry")]
    return "flying" in phases and phases[-1] == "landed"


def test_that_a_run_whose_stderr_is_a_full_pipe_nobody_reads_lands_and_says_it_all_once_read(
    recording: Path, tmp_path: Path
) -> None:
    log = tmp_path / "log"
    read_end, write_end = full_pipe()
    argv = [sys.executable, "-m", "controller", "run", "--source", f"replay:{recording}", "--backend", "sim",
            "--no-report", "--log", str(log), "--status", "on", "--json-summary"]  # fmt: skip
    process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=write_end, cwd=REPO_ROOT)
    os.close(write_end)
    with reaped(process):
        try:  # the whole flight, landed, while nothing reads its stderr (before: the loop hung in its first write)
            _wait_for(lambda: (log / "flight.jsonl").exists() and _landed_after_flying(log / "flight.jsonl"), 90.0)
            landed_unread = _landed_after_flying(log / "flight.jsonl")
        finally:
            with os.fdopen(read_end, "rb") as reader:  # now it reads: the run can say its last lines and exit
                stderr = reader.read().decode().lstrip(".")
        out, _ = process.communicate(timeout=60)
    assert landed_unread, "the run did not fly and land while its stderr was not read"
    summary = last_json(out, stderr)
    assert process.returncode == 0 and summary["landed"] and summary["exit_reason"] == "flight complete", summary
    messages = [m for record in read_flight_log(log / "flight.jsonl") for m in record["messages"]]
    said = re.findall(r"\r\x1b\[K([^\n]*)\n", stderr)
    assert messages and said == messages, (said, messages)
    assert "handpilot run: flight complete" in stderr.splitlines()[-1]


def test_that_stderr_is_given_back_when_the_runs_last_clean_up_fails(
    recording: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A flight log whose close fails (a disk gone at the end) raised out of the clean-up before stderr was given
    back: the traceback and the run's last line went only to the status line's queue, lost as Python exited. Now
    stderr is the terminal again and the line is closed whatever the clean-up raised (test fails before)."""
    from controller.report.flightlog import FlightLogWriter

    def close_fails(self: FlightLogWriter) -> bool:
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(FlightLogWriter, "close_or_discard", close_fails)
    terminal = io.StringIO()
    monkeypatch.setattr(sys, "stderr", terminal)
    profile = load_profile(None)
    clock = FakeClock(0.5)
    status = StatusLine(terminal)
    feed = ReplayFeed(recording, start_s=None, reader=HandReader(profile))
    with pytest.raises(OSError, match="Input/output error"):
        run_daemon(
            profile, feed, SimBackend(profile.backend.sim, clock), clock, log_dir=tmp_path / "log", status=status
        )
    assert sys.stderr is terminal
    print("after the run", file=sys.stderr)
    assert "after the run" in terminal.getvalue()
