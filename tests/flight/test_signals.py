"""Stop signals and the loop watchdog, in-process: what each signal means, and a stalled loop still lands."""

from __future__ import annotations

import os
import pty
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from controller.flight.signals import (
    EMERGENCY,
    LAND,
    TERMINAL_STOPS,
    InterruptCounter,
    RunInterrupted,
    StopSignalsHeard,
)
from controller.flight.watchdog import LoopWatchdog, TickStall
from controller.stop_signals import STOP_SIGNALS

REPO_ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT])
def test_that_repeated_service_signals_only_ever_mean_land(signum: int) -> None:
    counter = InterruptCounter()
    for _ in range(5):
        counter.interrupt(signum, from_terminal=False)
    assert counter.count == LAND
    assert counter.received == [signal.Signals(signum).name] * 5


def test_that_only_a_second_sigint_typed_at_the_terminal_escalates() -> None:
    sent = InterruptCounter()
    sent.interrupt(signal.SIGINT, from_terminal=False)
    sent.interrupt(signal.SIGINT, from_terminal=False)
    assert sent.count == LAND  # kill -INT twice from a script: still only a landing
    typed = InterruptCounter()
    typed.interrupt(signal.SIGTERM, from_terminal=False)
    typed.interrupt(signal.SIGINT, from_terminal=True)
    assert typed.count == LAND  # one typed Ctrl-C after a SIGTERM is not a double Ctrl-C
    typed.interrupt(signal.SIGINT, from_terminal=True)
    assert typed.count == EMERGENCY


def test_that_every_stop_signal_before_the_loop_raises_once_then_is_counted() -> None:
    for signum in STOP_SIGNALS:
        counter = InterruptCounter()
        with StopSignalsHeard(counter):
            counter.raise_until_loop()
            counter.stage = "connecting to tello:127.0.0.1:9"
            with pytest.raises(RunInterrupted) as caught:
                os.kill(os.getpid(), signum)
                time.sleep(1.0)  # the handler runs in this (main) thread and ends the wait at once
            assert caught.value.signal_name == signal.Signals(signum).name
            assert "while connecting to tello:127.0.0.1:9" in str(caught.value)
            os.kill(os.getpid(), signum)  # during the clean-up: counted, never raised
            assert counter.count == LAND
        assert signal.getsignal(signum) is not None


def test_that_a_signal_that_came_while_loading_ends_the_start_at_once() -> None:
    counter = InterruptCounter()
    with StopSignalsHeard(counter):
        os.kill(os.getpid(), signal.SIGHUP)  # counted: the libraries are still loading
        counter.stage = "starting"
        with pytest.raises(RunInterrupted, match="SIGHUP while starting"):
            counter.raise_until_loop()


def test_that_signals_in_the_loop_are_only_counted() -> None:
    counter = InterruptCounter()
    with StopSignalsHeard(counter):
        counter.loop_started()
        for signum in STOP_SIGNALS:
            os.kill(os.getpid(), signum)
        assert counter.count == LAND  # no terminal here: the SIGINT does not count as typed
        assert counter.received == [s.name for s in STOP_SIGNALS]


class _Drone:
    """A backend stand-in that only counts lands (the watchdog calls nothing else)."""

    uri = "test"

    def __init__(self) -> None:
        self.lands = 0
        self.landed = threading.Event()

    def land(self) -> None:
        self.lands += 1
        self.landed.set()


def test_that_the_watchdog_lands_a_stalled_airborne_loop_once_per_stall() -> None:
    drone = _Drone()
    watchdog = LoopWatchdog(drone, timeout_s=0.3)  # type: ignore[arg-type]  # a drone that only lands: all the watchdog calls
    watchdog.start()
    try:
        for _ in range(10):  # a loop ticking at 20 Hz: nothing happens
            watchdog.beat(airborne=True)
            time.sleep(0.05)
        assert drone.lands == 0
        assert drone.landed.wait(2.0), "a loop stalled while airborne was not landed"
        time.sleep(0.5)
        assert drone.lands == 1  # once per stall, not every poll
        fired = watchdog.take_fired()
        assert len(fired) == 1 and "stopped ticking" in fired[0]
        assert watchdog.take_fired() == []
    finally:
        watchdog.stop()


def test_that_the_watchdog_leaves_a_drone_on_the_ground_alone() -> None:
    drone = _Drone()
    watchdog = LoopWatchdog(drone, timeout_s=0.2)  # type: ignore[arg-type]  # a drone that only lands: all the watchdog calls
    watchdog.start()
    try:
        watchdog.beat(airborne=False)
        time.sleep(0.6)
        assert drone.lands == 0
    finally:
        watchdog.stop()


def test_that_the_stall_hook_blocks_once_and_only_airborne_in_its_state(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HANDPILOT_TEST_STALL_TICK", "executing:0.2")
    stall = TickStall.from_env()
    assert stall is not None

    blocks: list[float] = []  # the sleeps asked for, not timed: a busy machine's late wake-up is no second block
    monkeypatch.setattr(time, "sleep", blocks.append)  # the watchdog's time module is this one
    stall.maybe_block("executing", flying=False)
    stall.maybe_block("hover", flying=True)
    assert blocks == []
    stall.maybe_block("executing", flying=True)
    assert blocks == [0.2]
    stall.maybe_block("executing", flying=True)
    assert blocks == [0.2]  # once only


# A background job of a terminal with ``tostop`` writes to it (what the status line does after Ctrl-Z under uv
# stopped uv): it prints "wrote" when the write went through, "stopped" when SIGTTOU stopped it.
_BACKGROUND_WRITE = """
import fcntl, os, signal, sys, termios
from controller.flight.signals import InterruptCounter, StopSignalsHeard
fcntl.ioctl(0, termios.TIOCSCTTY, 0)
attrs = termios.tcgetattr(0)
attrs[3] |= termios.TOSTOP
termios.tcsetattr(0, termios.TCSANOW, attrs)
child = os.fork()
if child == 0:
    os.setpgid(0, 0)  # a process group that is not the terminal's foreground one: a background job
    if sys.argv[1] == "heard":
        with StopSignalsHeard(InterruptCounter()):
            os.write(0, b"status line")
    else:
        os.write(0, b"status line")
    os._exit(0)
_, status = os.waitpid(child, os.WUNTRACED)
if os.WIFSTOPPED(status):
    os.kill(child, signal.SIGKILL)
    os.waitpid(child, 0)
print("stopped" if os.WIFSTOPPED(status) else "wrote")
"""


@pytest.mark.parametrize(("heard", "outcome"), [("heard", "wrote"), ("bare", "stopped")])
def test_that_a_background_run_writing_to_a_tostop_terminal_is_not_stopped(heard: str, outcome: str) -> None:
    terminal, terminal_side = pty.openpty()
    try:
        done = subprocess.run(
            [sys.executable, "-c", _BACKGROUND_WRITE, heard], stdin=terminal_side, stdout=subprocess.PIPE,
            start_new_session=True, timeout=60, check=True, cwd=REPO_ROOT,
        )  # fmt: skip
    finally:
        os.close(terminal_side)
        os.close(terminal)
    assert done.stdout.decode().strip() == outcome  # "bare": the test can see a stopped writer


def test_that_terminal_stops_are_ignored_while_heard_and_given_back_after() -> None:
    for sig in TERMINAL_STOPS:
        signal.signal(sig, signal.SIG_DFL)
    with StopSignalsHeard(InterruptCounter()):
        assert [signal.getsignal(s) for s in TERMINAL_STOPS] == [signal.SIG_IGN] * len(TERMINAL_STOPS)
    assert [signal.getsignal(s) for s in TERMINAL_STOPS] == [signal.SIG_DFL] * len(TERMINAL_STOPS)


def test_that_the_programs_first_line_hears_the_stop_signals() -> None:
    """controller/__main__.py writes STOP_SIGNALS out (importing them would cost the time it is first to save)."""
    probe = "import controller.__main__ as m; print(sorted(m._BEFORE))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, check=True)
    assert done.stdout.strip() == str(sorted(int(s) for s in STOP_SIGNALS))


def test_that_fly_on_the_real_clock_lands_a_stalled_loop_through_the_watchdog(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``handpilot fly`` runs the watchdog as ``run`` does: a loop stalled 3 s in the air is landed by it."""
    from controller.clock import MonotonicClock
    from controller.flight.fly import fly_saved_plan
    from controller.messages import Trajectory, frozen_array
    from controller.planning.planner import make_plan
    from controller.profile import Profile
    from controller.sim.synthetic_hand import shape_path

    monkeypatch.setenv("HANDPILOT_TEST_STALL_TICK", "executing:3")
    profile = Profile()
    t_s, path_m = shape_path("line", duration_s=2.0, rate_hz=30.0)
    plan = make_plan(Trajectory(frozen_array(t_s), frozen_array(path_m)), profile)
    summary = fly_saved_plan(plan, profile, "sim", clock=MonotonicClock())
    assert summary.watchdog_landings == 1, summary.failsafe_reason
    assert summary.landed is True and "watchdog" in summary.failsafe_reason


# Both nested-signal scripts end the same way: a SIGHUP to the process, a watchdog that names a deadlock (exit 7),
# then the count and the signals received ({received}: as the script reads them) on stdout.
_SIGHUP_THEN_REPORT = """
threading.Timer(10.0, lambda: (print("deadlock", flush=True), os._exit(7))).start()
with StopSignalsHeard(counter):
    counter.loop_started()
    os.kill(os.getpid(), signal.SIGHUP)
    for _ in range(100000):
        pass
    time.sleep(0.2)
print(counter.count, {received}, flush=True)
os._exit(0)
"""


def _run_nested(script: str) -> str:
    """Run a nested-signal script in a fresh interpreter; its stdout (it must exit 0: 7 is a deadlock)."""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, cwd=REPO_ROOT)
    assert done.returncode == 0, (done.stdout, done.stderr[-2000:])
    return done.stdout.strip()


# A second stop signal whose handler runs inside the first one's (CPython runs a pending handler between any two
# bytecodes of the main thread): injected at the worst moment, while the first holds the counter's lock.
_NESTED_SIGNAL = """
import os, signal, threading, time
from controller.flight.signals import InterruptCounter, StopSignalsHeard

counter = InterruptCounter()

class Received(list):
    sent = False

    def append(self, item):
        if not Received.sent:  # SIGTERM now, inside the SIGHUP handler (inside its lock: _NESTED_AFTER_THE_FIRST)
            Received.sent = True
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):  # a few bytecodes: the pending handler runs here
                pass
        super().append(item)

counter.received = Received()
""" + _SIGHUP_THEN_REPORT.format(received="sorted(counter.received)")


def test_that_a_stop_signal_inside_the_first_ones_handler_is_counted_and_never_deadlocks_the_loop() -> None:
    assert _run_nested(_NESTED_SIGNAL) == f"{LAND} ['SIGHUP', 'SIGTERM']"


_NESTED_AFTER_THE_FIRST = """
import os, signal, threading, time
from controller.flight.signals import InterruptCounter, StopSignalsHeard

class Counter(InterruptCounter):
    sent = False

    @property
    def _land(self):
        return self.__dict__.get("land", False)

    @_land.setter
    def _land(self, value):
        if value and not Counter.sent:  # SIGTERM now, inside the SIGHUP handler, as it sets the land
            Counter.sent = True
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):  # a few bytecodes: the pending handler runs here
                pass
        self.__dict__["land"] = value

counter = Counter()
""" + _SIGHUP_THEN_REPORT.format(received="counter.received")


def test_that_the_first_signal_stays_first_when_a_second_comes_inside_its_handler() -> None:
    """SIGTERM inside SIGHUP's handler, after it set the land: received read SIGTERM first, so deliver_again and
    summary.signals named the second signal (review R3, finding 7)."""
    assert _run_nested(_NESTED_AFTER_THE_FIRST) == f"{LAND} ['SIGHUP', 'SIGTERM']"
