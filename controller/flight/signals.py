"""What a stop signal means to a run: land and exit; only a deliberate double Ctrl-C stops the motors.

SIGINT, SIGTERM, SIGHUP, SIGQUIT and SIGTSTP all ask for "land and exit" while airborne and "exit" on the ground.
A drone cannot be paused: Ctrl-Z (SIGTSTP) left to stop the process would stop the loop and the watchdog with
it, and the drone would fly on at its last rc until its own 15 s auto-land, out of the volume.
Repeating them changes nothing: a service manager, a supervisor script or a closing terminal may send
several, and none of them means "cut the motors". The one escalation is a second SIGINT that comes from
the terminal the run is the foreground job of (a person pressed Ctrl-C twice, as the help says): that
is an emergency stop. A SIGINT sent with ``kill`` while the run is in the background, or when it has
no terminal at all (a service, an SSH session that dropped), never escalates.

The loop reads ``InterruptCounter.count`` each tick: 0 nothing, 1 land and exit, 2 emergency stop.
Before the loop starts (loading the profile, reading a replay, connecting to a drone) nothing flies,
so the first stop signal raises ``RunInterrupted`` in the main thread instead: every wait in those
stages (a Tello connect polls with short timeouts) ends within one poll interval. Later signals,
and every signal once the loop runs, are only counted, so the clean-up that lands the drone is
never cut short by a second signal.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from types import FrameType

from controller.stop_signals import STOP_SIGNALS

# Ignored while stop signals are heard: under ``uv run`` Ctrl-Z stops uv, which leaves this process a background
# job; with ``stty tostop`` its next status-line write would then stop it (SIGTTOU) airborne, its loop and watchdog
# with it. Ignored, not caught: a caught SIGTTOU restarts the write, which signals again, in a loop.
TERMINAL_STOPS: tuple[signal.Signals, ...] = (signal.SIGTTOU, signal.SIGTTIN)
LAND = 1  # ``count``: land (airborne) and exit
EMERGENCY = 2  # ``count``: stop the motors now


class RunInterrupted(BaseException):
    """A stop signal before the flight loop started (a BaseException: no ``except Exception`` swallows it)."""

    def __init__(self, signal_name: str, stage: str) -> None:
        super().__init__(f"interrupted by {signal_name} while {stage}")
        self.signal_name = signal_name
        self.stage = stage


class InterruptCounter:
    """The stop signals of one run, as the loop reads them (``count``), thread-safe and signal-safe."""

    def __init__(self) -> None:
        # Re-entrant: CPython runs a signal's handler between any two bytecodes of the main thread, so a second stop
        # signal can run inside the first one's handler, on the same thread (a plain Lock deadlocked the loop there).
        self._lock = threading.RLock()
        self._land = False
        self._terminal_interrupts = 0
        self._raise_before_loop = False
        self.received: list[str] = []  # signal names in the order they came
        self.stage = "starting"  # what the run is doing, for the message of an interrupted start

    @property
    def count(self) -> int:
        """0: carry on; 1 (LAND): land and exit; 2 (EMERGENCY): a deliberate double Ctrl-C."""
        if self._terminal_interrupts >= 2:
            return EMERGENCY
        return LAND if self._land else 0

    def interrupt(self, signum: int = signal.SIGINT, from_terminal: bool = True) -> None:
        """Note one stop signal. The default is an operator's Ctrl-C at the terminal (what tests inject).

        Its name is noted first, before the lock: a second signal whose handler runs inside this one then comes
        after it in ``received`` (a few bytecodes at the handler's entry are the only window left)."""
        self.received.append(signal.Signals(signum).name)
        with self._lock:
            self._land = True
            if signum == signal.SIGINT and from_terminal:
                self._terminal_interrupts += 1
            raise_now = self._raise_before_loop
            self._raise_before_loop = False  # at most once: a second signal must not cut the clean-up short
        if raise_now:
            raise RunInterrupted(signal.Signals(signum).name, self.stage)

    def request_land(self) -> None:
        """A land asked for without a signal (the live view's LAND button): land and exit, never escalates."""
        with self._lock:
            self._land = True

    def raise_until_loop(self) -> None:
        """Until ``loop_started``, the first stop signal raises RunInterrupted (nothing flies yet).

        A signal that already came (while the program was still importing its libraries) raises now.
        """
        with self._lock:
            first = self.received[0] if self.received else None
            self._raise_before_loop = first is None
        if first is not None:
            raise RunInterrupted(first, self.stage)

    def deliver_again(self) -> None:
        """Send the first stop signal that came to this process again, once its handlers are gone: a command
        that does not land on stop signals then ends as it would have without them (Ctrl-C: KeyboardInterrupt)."""
        if self.received:
            signal.raise_signal(signal.Signals[self.received[0]])

    def loop_started(self) -> None:
        """From now on signals are only counted: the loop lands the drone and exits."""
        self.stage = "flying"
        self._raise_before_loop = False


def sigint_from_terminal() -> bool:
    """True when this process is the foreground job of its controlling terminal: Ctrl-C comes from there.

    A tty sends SIGINT to its foreground process group only, so a SIGINT received while we are that
    group was (almost surely) typed. Without a terminal (a service, a pipe, a dropped SSH session)
    no SIGINT counts as typed.
    """
    for stream in (sys.stdin, sys.stderr, sys.stdout):
        try:
            fd = stream.fileno()
            if os.isatty(fd):
                return os.tcgetpgrp(fd) == os.getpgrp()
        except (AttributeError, OSError, ValueError):
            continue
    return False


class StopSignalsHeard:
    """STOP_SIGNALS routed to ``counter``, TERMINAL_STOPS ignored, from ``with`` until ``release`` or its end.

    Main thread only. Signals are counted; the run's code asks for them to raise while it starts
    (``raise_until_loop``). ``release`` gives back the handling there was before, early: a command that does not
    land on stop signals gets Python's own back once it is known.
    """

    def __init__(self, counter: InterruptCounter, before: dict[int, signal._HANDLER] | None = None) -> None:
        """``before``: the handling to give back on ``release`` when the one found on ``with`` is not it (the
        program's first line put in handlers of its own that only note signals: controller/__main__.py)."""
        self.counter = counter
        self._before = before
        self._previous: dict[int, signal._HANDLER] = {}  # typeshed's name; no typing import here

    def __enter__(self) -> InterruptCounter:
        def handler(signum: int, frame: FrameType | None) -> None:
            self.hear(signum)

        found = {int(sig): signal.signal(sig, handler) for sig in STOP_SIGNALS}
        self._previous = found if self._before is None else {sig: self._before.get(sig, found[sig]) for sig in found}
        self._previous.update({int(sig): signal.signal(sig, signal.SIG_IGN) for sig in TERMINAL_STOPS})
        return self.counter

    def hear(self, signum: int) -> None:
        """Count one stop signal, as the handler does (one noted before the handlers were in, too)."""
        self.counter.interrupt(signum, from_terminal=signum == signal.SIGINT and sigint_from_terminal())

    def __exit__(self, *exc: object) -> None:
        self.release()

    def release(self) -> None:
        """The handling there was before (once: a second call changes nothing)."""
        previous, self._previous = self._previous, {}
        for sig, old in previous.items():
            signal.signal(sig, old)
