"""Benchmark: Python calls per control tick, by state, on a simulated-clock replay (deterministic).

Tick compute time on the real loop is mostly the tick's own work on cold caches (after the 49 ms sleep each
tick costs several times what it costs back to back), and fewer calls and fewer objects touched per tick is
what lowered it (docs/realtime.md). Timing needs a quiet machine (tools/bench/daemon_timing.py); the count of
calls does not: this replays the scripted figure-8 interaction (capture, confirm, flight, landing) through
``run_daemon`` on a FakeClock against the simulated Tello and counts, with ``sys.setprofile``, every call
made between one tick's start and the next (Python functions and C builtins alike), per state the tick ended
in. What runs off the tick on the real clock is left out: the plant identifier's fit, the planner's jobs, the
replay's stamping of its frames once the first read places it; so are the counter's own wrappers. The simulated
clock starts off the recording's zero, as the real clock does, so that the replay's frames are stamped as they
are on the real clock. What the replay runs inline but the real clock hands over to the off-tick thread (a
flying tick's four jobs: the identifier's fit, the books, the garbage collection, the drift filter's reading) is
counted apart, as the loop hands them over (``handover``).

Goals (judged; exit 1 when one is missed, tools/bench/goals.py): executing <= 157 calls per tick, idle <= 60,
detecting <= 73; the hand-over <= 12 calls.

Run: uv run python tools/bench/tick_calls.py [--top N] [--clock-start-s S] [--wake-late-us US] [--goal NAME=LIMIT]
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
import tempfile
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
from goals import Judge, add_goal_arguments  # tools/bench/goals.py, beside this script

from controller.backends.sim import SimBackend
from controller.clock import FakeClock
from controller.flight import controller as flight_controller
from controller.flight import ticker
from controller.flight.after_tick import collect_garbage_due, off_tick_jobs
from controller.flight.daemon import run_daemon
from controller.perception.camera import CameraModel
from controller.perception.replay_feed import ReplayFeed
from controller.profile import load_profile
from controller.sim.interaction import write_interaction
from controller.trajectory.hand_reader import HandReader

GOALS = {"executing": 157.0, "idle": 60.0, "detecting": 73.0}  # calls per tick (about 5 % above the sixth round's)
HANDOVER_GOAL = 12.0  # calls to hand a flying tick's leftovers over on the real clock
OFF_THE_TICK = {  # (file, function): run on a worker or the planner on the real clock
    ("identifier.py", "_process"),
    ("drift_filter.py", "read"),
    ("tracker.py", "tracked_plans"),  # the hop and the wobbles
    ("controller.py", "plan_the_path"),
    ("replay_feed.py", "_stamp_range"),  # a replay's frames stamped on the caller's clock, once placed
}
# Where the simulated clock starts: off the recording's 0, as the real clock always is, so that the replay placed at
# the loop's first read stamps its frames (at 0.0 it hands out the recorded frames as they are: a replay that copied
# a frame on the loop as it handed it out counted 81 calls an idle tick here at 0.0, 103 at 0.5). Not far off: the
# clock's rounding at 1000.0 splits instants the simulated Tello shares with the ticks (a telemetry sample, an rc's
# arrival), an integration step each, 5 calls more an executing tick. Woken late (``--wake-late-us``), as the real
# clock is, no instant is shared at any clock time (docs/realtime.md).
CLOCK_START_S = 0.5


class LateClock(FakeClock):
    """A FakeClock that wakes a seeded 0..``max_late_s`` after each deadline, as a real sleep wakes a little late."""

    def __init__(self, start_s: float, max_late_s: float) -> None:
        super().__init__(start_s)
        self._max_late_s = max_late_s
        self._rng = np.random.default_rng(0)

    def sleep_until(self, deadline_s: float) -> None:
        super().sleep_until(deadline_s + self._rng.uniform(0.0, self._max_late_s))


class TickCounter:
    """Counts the calls of each tick (between two ``Ticker.next``) and files them under the tick's state."""

    def __init__(self) -> None:
        self.ticks: collections.Counter[str] = collections.Counter()
        self.calls: collections.Counter[str] = collections.Counter()
        self.python_calls: collections.Counter[str] = collections.Counter()
        self.functions: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
        self.first_calls: dict[str, int] = {}  # each state's first tick (executing: the takeoff tick)
        self.state: str | None = None  # the state the current tick ended in (None before the first)
        self._tick_calls = self._tick_python = 0
        self._tick_functions: collections.Counter[str] = collections.Counter()
        self._off_tick_depth = 0

    def profile(self, frame: FrameType, event: str, arg: Any) -> None:
        if frame.f_code.co_filename == __file__:  # the counter's own wrappers' calls are not the tick's
            return
        if event == "call":
            code = frame.f_code
            if (Path(code.co_filename).name, code.co_name) in OFF_THE_TICK:
                self._off_tick_depth += 1
            if self._off_tick_depth == 0:
                self._tick_calls += 1
                self._tick_python += 1
                self._tick_functions[f"{Path(code.co_filename).stem}.{code.co_name}"] += 1
        elif event == "return":
            code = frame.f_code
            if (Path(code.co_filename).name, code.co_name) in OFF_THE_TICK:
                self._off_tick_depth -= 1
        elif event == "c_call" and self._off_tick_depth == 0:
            self._tick_calls += 1
            self._tick_functions["C " + getattr(arg, "__qualname__", str(arg))] += 1

    def end_tick(self) -> None:
        """File the tick just over under its state, and start the next one."""
        if self.state is not None:
            self.ticks[self.state] += 1
            self.first_calls.setdefault(self.state, self._tick_calls)
            self.calls[self.state] += self._tick_calls
            self.python_calls[self.state] += self._tick_python
            self.functions[self.state].update(self._tick_functions)
        self._tick_calls = self._tick_python = self._off_tick_depth = 0
        self._tick_functions.clear()


def count_replay(clock_start_s: float = CLOCK_START_S, max_late_s: float = 0.0) -> TickCounter:
    """Fly the scripted figure-8 interaction once on a FakeClock from ``clock_start_s``, waking up to ``max_late_s``
    after each deadline, counting every tick's calls."""
    profile = load_profile(None)
    recording = write_interaction(
        Path(tempfile.mkdtemp()) / "figure8.jsonl", CameraModel.from_profile(profile.camera), "figure8"
    )
    clock = LateClock(clock_start_s, max_late_s) if max_late_s > 0.0 else FakeClock(clock_start_s)
    feed = ReplayFeed(recording, start_s=None, reader=HandReader(profile))
    counter = TickCounter()
    next_tick, controller_tick = ticker.Ticker.next, flight_controller.FlightController.tick

    def counted_next(self: ticker.Ticker) -> ticker.Tick:
        sys.setprofile(None)  # the ticker's own bookkeeping and wait are not the tick's work
        counter.end_tick()
        tick = next_tick(self)
        sys.setprofile(counter.profile)
        return tick

    def noted_tick(self: flight_controller.FlightController, *args: Any, **kwargs: Any) -> Any:
        out = controller_tick(self, *args, **kwargs)
        counter.state = out.state
        return out

    ticker.Ticker.next = counted_next  # type: ignore[method-assign]  # counted for this run
    flight_controller.FlightController.tick = noted_tick  # type: ignore[method-assign]  # counted for this run
    try:
        run_daemon(profile, feed, SimBackend(profile.backend.sim, clock), clock)
    finally:
        sys.setprofile(None)
        ticker.Ticker.next, flight_controller.FlightController.tick = next_tick, controller_tick  # type: ignore[method-assign]  # put back
    return counter  # (the last tick is not filed: its calls run into the end of the run)


def count_handover() -> int:
    """The calls the loop makes on the real clock to queue a flying tick's four off-tick jobs and hand them over."""
    after = off_tick_jobs(0)
    calls = 0

    def job(*_: object) -> None: ...

    def count(frame: FrameType, event: str, arg: Any) -> None:
        nonlocal calls
        if event in ("call", "c_call") and frame.f_code.co_filename != __file__:
            calls += 1

    def one_tick() -> None:  # the identifier's fit, the books, the garbage collection, the drift filter's reading
        after.post(job, 1)
        after.post(job, 2)
        after.post(collect_garbage_due)
        after.post(job, 3)
        after.end_tick()

    try:
        one_tick()  # warm
        after.drain(timeout_s=5.0)
        sys.setprofile(count)
        one_tick()
        sys.setprofile(None)
        after.drain(timeout_s=5.0)
    finally:
        sys.setprofile(None)
        after.shutdown()
    return calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--top", type=int, default=0, help="also list the N functions called most per executing tick")
    parser.add_argument(
        "--clock-start-s",
        type=float,
        default=CLOCK_START_S,
        help=f"where the simulated clock starts (default {CLOCK_START_S})",
    )
    parser.add_argument(
        "--wake-late-us",
        type=float,
        default=0.0,
        help="wake each tick a seeded 0..this many microseconds after its deadline, as the real clock (default 0: on it)",
    )
    add_goal_arguments(parser)
    args = parser.parse_args()
    if not math.isfinite(args.clock_start_s) or args.clock_start_s < 0.0:
        parser.error(f"--clock-start-s must be a time >= 0 s, got {args.clock_start_s}")
    if not 0.0 <= args.wake_late_us < 1000.0:
        parser.error(f"--wake-late-us must be 0 or more and under 1000 (a tick is 50 ms), got {args.wake_late_us}")
    judge = Judge("tick_calls", args.goal)
    counter = count_replay(args.clock_start_s, args.wake_late_us * 1e-6)
    print("| state | ticks | calls per tick | of them Python functions |\n|---|---|---|---|")
    for state, ticks in counter.ticks.items():
        calls, python = counter.calls[state] / ticks, counter.python_calls[state] / ticks
        print(f"| {state} | {ticks} | {calls:.1f} | {python:.1f} |")
    for name, count in counter.functions["executing"].most_common(args.top):
        print(f"{count / counter.ticks['executing']:7.2f} {name}")
    print()
    print(
        "first tick of each state (executing's: the takeoff tick): "
        + ", ".join(f"{state} {calls}" for state, calls in counter.first_calls.items())
    )
    handover = count_handover()
    print(f"handing a flying tick's four off-tick jobs over on the real clock: {handover} calls\n")
    for state, limit in GOALS.items():
        ticks = counter.ticks[state]
        judge.at_most(f"{state}_calls_per_tick", counter.calls[state] / ticks if ticks else float("nan"), limit)
    judge.at_most("handover_calls", handover, HANDOVER_GOAL)
    raise SystemExit(judge.verdict())


if __name__ == "__main__":
    main()
