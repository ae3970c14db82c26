"""Benchmark: what lands inside a control tick on the real clock (collections, imports, faults, waits), by stage.

A tick's compute time on the real clock is the tick's own work plus whatever lands inside it: a garbage
collection (the loop's own, or another thread's holding the GIL), a module imported on first use, pages touched
for the first time, a wait for the GIL or the core. This replays the scripted figure-8 interaction (capture,
confirm, flight, landing) through ``run_daemon`` on the monotonic clock against the simulated Tello, as
tools/bench/daemon_timing.py flies it (the loop at the profile's real-time priority, its leftovers on the
off-tick thread; with ``--perception`` a LiveFeed runs MediaPipe on daemon_timing's video beside it, in its own
process on the last core, and with ``--view`` the live view is served with its page open), and records every collection of every thread (``gc.callbacks``),
every module imported on the loop's thread while a tick runs (``sys.addaudithook``) and, per tick: its wall and
CPU time, the minor page faults and the voluntary (a wait: the GIL, a lock) and involuntary (preempted) context
switches of the loop's thread (``getrusage(RUSAGE_THREAD)``), the tracked objects allocated net, and the time of
each stage (the feed, the telemetry, the controller, the command, the books, the hand-over). It prints the
counts and the slowest ticks with their stages, to tell the tick's own work from what landed in it. Before the
replays, ``--spin-s`` seconds of a bare loop reading the clock at the loop's priority (50 ms spinning, 50 ms asleep,
no tick code at all) give the platform's own stalls to compare with: each spin's worst gap between two reads, for
the spins its thread kept the core through (no context switch), reported, not judged.

Timing figures need a quiet machine; the counts do not. Goals (judged; exit 1 when one is missed,
tools/bench/goals.py): no collection and no import inside a tick.

Run: uv run python tools/bench/tick_events.py [--replays N] [--perception] [--view] [--spin-s S] [--slowest N]
     [--goal NAME=LIMIT]
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import gc
import os
import resource
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from daemon_timing import DEFAULT_VIDEO, PerceptionLoad, view_open  # beside this script: what it flies beside the loop
from goals import Judge, add_goal_arguments, stop_without_shared_data  # tools/bench/goals.py, beside this script

from controller.backends.sim import SimBackend
from controller.clock import MonotonicClock
from controller.flight import after_tick, daemon, ticker
from controller.flight import controller as flight_controller
from controller.perception.camera import CameraModel
from controller.perception.replay_feed import ReplayFeed
from controller.profile import Profile, load_profile
from controller.scheduling import keep_loop_off_the_perception_core, set_realtime_priority
from controller.sim.interaction import write_interaction
from controller.trajectory.hand_reader import HandReader

GOALS = {"collections_inside_ticks": 0.0, "imports_on_ticks": 0.0}
SPIN_S, SPIN_REST_S = 0.05, 0.05  # the bare loop's spin and its sleep between spins, as a tick and the loop's wait


@dataclass(slots=True)
class Collection:
    """One garbage collection: its thread, generation and span on time.monotonic()."""

    thread: str
    generation: int
    start_s: float
    end_s: float


@dataclass(slots=True)
class TickRecord:
    """One tick of the loop, as it ran: its span, its state, what its thread did and met meanwhile."""

    replay: int
    index: int
    start_s: float
    end_s: float = 0.0
    state: str = ""
    cpu_ms: float = 0.0
    minor_faults: int = 0
    waits: int = 0  # voluntary context switches of the loop's thread: the GIL, a lock
    preempted: int = 0  # involuntary ones
    allocated: int = 0  # tracked objects allocated net (gc's young count; the collector is off on the tick)
    stages_ms: dict[str, float] = field(default_factory=dict)

    @property
    def wall_ms(self) -> float:
        return 1e3 * (self.end_s - self.start_s)


def inside(collections_seen: list[Collection], ticks: list[TickRecord]) -> list[tuple[Collection, TickRecord]]:
    """Each collection that overlapped a tick's span, with that tick (both lists in time order)."""
    found = []
    first = 0
    for event in sorted(collections_seen, key=lambda c: c.start_s):
        while first < len(ticks) and ticks[first].end_s <= event.start_s:
            first += 1
        for tick in ticks[first:]:
            if tick.start_s >= event.end_s:
                break
            found.append((event, tick))
            break
    return found


class Recorder:
    """Installs the hooks (collections, imports, the ticker's and the stages' wrappers) and keeps what they saw."""

    STAGES = (
        ("feed", ReplayFeed, "latest"),
        ("telemetry", SimBackend, "telemetry"),
        ("controller", flight_controller.FlightController, "tick"),
        ("books", daemon.TickBooks, "keep"),
        ("hand-over", after_tick.AfterTick, "end_tick"),
    )

    def __init__(self) -> None:
        self.collections: list[Collection] = []
        self.ticks: list[TickRecord] = []
        self.imports: collections.Counter[str] = collections.Counter()
        self.replay = 0
        self._current: TickRecord | None = None
        self._usage: Any = None
        self._cpu_s = 0.0
        self._young = 0
        self._gc_started: dict[int, float] = {}
        self._loop = threading.get_ident()

    def on_collection(self, phase: str, info: dict[str, Any]) -> None:
        now_s = time.monotonic()
        thread = threading.get_ident()
        if phase == "start":
            self._gc_started[thread] = now_s
            return
        started_s = self._gc_started.pop(thread, now_s)
        self.collections.append(Collection(threading.current_thread().name, info["generation"], started_s, now_s))

    def on_audit(self, event: str, args: tuple[Any, ...]) -> None:
        if event == "import" and self._current is not None and threading.get_ident() == self._loop:
            self.imports[str(args[0])] += 1

    def start_tick(self, index: int) -> None:
        self._usage = resource.getrusage(resource.RUSAGE_THREAD)
        self._young = gc.get_count()[0]
        self._cpu_s = time.thread_time()
        self._current = TickRecord(self.replay, index, time.monotonic())

    def note_state(self, state: str) -> None:
        if self._current is not None:
            self._current.state = state

    def end_tick(self) -> None:
        """The tick just over, kept (its span ends as the loop asks for the next)."""
        tick = self._current
        if tick is None:
            return
        tick.end_s = time.monotonic()
        tick.cpu_ms = 1e3 * (time.thread_time() - self._cpu_s)
        usage = resource.getrusage(resource.RUSAGE_THREAD)
        tick.minor_faults = usage.ru_minflt - self._usage.ru_minflt
        tick.waits = usage.ru_nvcsw - self._usage.ru_nvcsw
        tick.preempted = usage.ru_nivcsw - self._usage.ru_nivcsw
        tick.allocated = gc.get_count()[0] - self._young
        self.ticks.append(tick)
        self._current = None

    def end_run(self) -> None:
        """A run's last tick never ends in a ``next``: dropped, as the ticker drops it."""
        self._current = None

    def staged(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            started_s = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                tick = self._current
                if tick is not None and threading.get_ident() == self._loop:
                    tick.stages_ms[name] = tick.stages_ms.get(name, 0.0) + 1e3 * (time.perf_counter() - started_s)

        return timed


@contextlib.contextmanager
def installed(recorder: Recorder) -> Iterator[None]:
    """The recorder's hooks in place for the duration: the ticker, the stages and the state, collections, imports."""
    next_tick, execute = ticker.Ticker.next, daemon.execute
    originals = [(owner, name, getattr(owner, name)) for _, owner, name in Recorder.STAGES]

    def recorded_next(self: ticker.Ticker) -> ticker.Tick:
        recorder.end_tick()
        tick = next_tick(self)
        recorder.start_tick(tick.index)
        return tick

    for stage, owner, name in Recorder.STAGES:
        setattr(owner, name, recorder.staged(stage, getattr(owner, name)))
    timed_tick = flight_controller.FlightController.tick

    def noted_tick(self: flight_controller.FlightController, *args: Any, **kwargs: Any) -> Any:
        out = timed_tick(self, *args, **kwargs)
        recorder.note_state(out.state)
        return out

    flight_controller.FlightController.tick = noted_tick  # type: ignore[method-assign]
    ticker.Ticker.next = recorded_next  # type: ignore[method-assign]
    daemon.execute = recorder.staged("command", execute)
    gc.callbacks.append(recorder.on_collection)
    sys.addaudithook(recorder.on_audit)  # (it cannot be removed: it records nothing once no tick runs)
    try:
        yield
    finally:
        recorder.end_run()
        gc.callbacks.remove(recorder.on_collection)
        ticker.Ticker.next, daemon.execute = next_tick, execute  # type: ignore[method-assign]
        for owner, name, original in originals:
            setattr(owner, name, original)


def platform_stalls(seconds: float, priority: int) -> tuple[str, int, list[float]]:
    """Why ``priority`` was refused (or ""), the spins made over ``seconds``, and the worst gap between two clock reads
    of each spin a bare thread at that priority kept its core through: time the machine took from a running thread."""
    gaps: list[float] = []
    refused: list[str] = []
    spins = 0

    def spin() -> None:
        nonlocal spins
        refused.append(set_realtime_priority(priority) if priority > 0 else "")
        until_s = time.monotonic() + seconds
        while time.monotonic() < until_s:
            before = resource.getrusage(resource.RUSAGE_THREAD)
            last_s = time.perf_counter()
            end_s, worst_s = last_s + SPIN_S, 0.0
            while last_s < end_s:
                now_s = time.perf_counter()
                if now_s - last_s > worst_s:
                    worst_s = now_s - last_s
                last_s = now_s
            after = resource.getrusage(resource.RUSAGE_THREAD)
            spins += 1
            if after.ru_nvcsw == before.ru_nvcsw and after.ru_nivcsw == before.ru_nivcsw:
                gaps.append(worst_s)
            time.sleep(SPIN_REST_S)

    spinner = threading.Thread(target=spin, name="bare-spinner")
    spinner.start()
    spinner.join()
    return refused[0], spins, sorted(gaps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--replays", type=int, default=3, help="replays of the interaction (default 3, ~35 s each)")
    parser.add_argument("--slowest", type=int, default=8, help="the slowest ticks listed, with their stages")
    parser.add_argument(
        "--perception", action="store_true", help="MediaPipe on a video beside the loop, as daemon_timing"
    )
    parser.add_argument("--view", action="store_true", help="the live view served, its page open, every replay")
    parser.add_argument(
        "--spin-s", type=float, default=10.0, help="seconds of the bare clock-reading loop first (0: none; default 10)"
    )
    add_goal_arguments(parser)
    args = parser.parse_args()
    judge = Judge("tick_events", args.goal)
    profile = load_profile(None)
    recording = write_interaction(
        Path(tempfile.mkdtemp()) / "figure8.jsonl", CameraModel.from_profile(profile.camera), "figure8"
    )
    recorder = Recorder()
    priority = profile.control.realtime_priority
    if args.spin_s > 0:
        refused, spins, gaps = platform_stalls(args.spin_s, priority)
        if gaps:
            print(
                f"the platform, a bare loop reading the clock{'' if refused else f' at SCHED_FIFO {priority}'}: "
                f"{len(gaps)} of {spins} spins of {1e3 * SPIN_S:g} ms kept the core through; their worst gap between two reads "
                f"median {1e3 * gaps[len(gaps) // 2]:.3f} ms, p99 {1e3 * gaps[int(0.99 * (len(gaps) - 1))]:.3f} ms, "
                f"max {1e3 * gaps[-1]:.3f} ms; spins with a gap over 1 ms: {sum(g > 1e-3 for g in gaps)}",
                flush=True,
            )
    with contextlib.ExitStack() as beside:
        if args.perception:
            stop_without_shared_data("tick_events")
            cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
            keep_loop_off_the_perception_core()
            worker_cpu = cores[-1] if len(cores) >= 2 else None
            beside.enter_context(PerceptionLoad(DEFAULT_VIDEO, profile, worker_cpu, priority, max(priority - 1, 0)))
            time.sleep(3.0)  # the model loaded before the first tick, as daemon_timing waits
        replay_ticks(args.replays, profile, recording, recorder, args.view)
    report(recorder, args.slowest, judge)


def replay_ticks(replays: int, profile: Profile, recording: Path, recorder: Recorder, view: bool) -> None:
    """Fly the recorded interaction ``replays`` times on the real clock, the recorder's hooks in place."""
    with installed(recorder), tempfile.TemporaryDirectory() as logs:
        for replay in range(replays):
            recorder.replay = replay + 1
            recorder.end_run()
            clock = MonotonicClock()
            feed = ReplayFeed(recording, start_s=None, reader=HandReader(profile))
            with view_open(profile) if view else contextlib.nullcontext() as hub:
                summary = daemon.run_daemon(
                    profile,
                    feed,
                    SimBackend(profile.backend.sim, clock),
                    clock,
                    log_dir=Path(logs) / f"run{replay}",
                    realtime_priority=profile.control.realtime_priority,
                    observer=hub,
                )
            print(
                f"replay {replay + 1}: {summary.ticks} ticks, {summary.exit_reason}, real-time priority "
                f"{summary.realtime_priority}, tick compute p99 {summary.tick_compute_p99_ms:.3f} ms",
                flush=True,
            )


def report(recorder: Recorder, slowest: int, judge: Judge) -> None:
    """Print what landed inside the ticks and the slowest ticks; judge the goals and exit."""
    ticks, landed = recorder.ticks, inside(recorder.collections, recorder.ticks)
    by_thread = collections.Counter(f"{c.thread} gen {c.generation}" for c in recorder.collections)
    print(f"\n{len(ticks)} ticks; collections (outside the loop too): {dict(sorted(by_thread.items()))}")
    for event, tick in landed:
        print(
            f"  inside replay {tick.replay} tick {tick.index} ({tick.state}, {tick.wall_ms:.2f} ms): {event.thread} "
            f"gen {event.generation}, {1e3 * (event.end_s - event.start_s):.2f} ms"
        )
    print(f"imports on the loop during a tick: {dict(recorder.imports) or 'none'}")
    print(
        f"ticks with a wait (voluntary switch) {sum(1 for t in ticks if t.waits)}, preempted "
        f"{sum(1 for t in ticks if t.preempted)}, with minor page faults {sum(1 for t in ticks if t.minor_faults)} "
        f"({sum(t.minor_faults for t in ticks)} faults); tracked objects allocated a tick "
        f"{sum(t.allocated for t in ticks) / max(len(ticks), 1):.1f} (mean)"
    )
    print(f"\nslowest {slowest} ticks (wall ms / CPU ms, faults, waits, preempted; stages ms):")
    for tick in sorted(ticks, key=lambda t: -t.wall_ms)[:slowest]:
        stages = ", ".join(f"{name} {ms:.3f}" for name, ms in tick.stages_ms.items())
        print(
            f"  replay {tick.replay} tick {tick.index} {tick.state}: {tick.wall_ms:.3f} / {tick.cpu_ms:.3f}, "
            f"{tick.minor_faults}, {tick.waits}, {tick.preempted}; {stages}"
        )
    print()
    judge.at_most("collections_inside_ticks", len(landed), GOALS["collections_inside_ticks"])
    judge.at_most("imports_on_ticks", sum(recorder.imports.values()), GOALS["imports_on_ticks"])
    raise SystemExit(judge.verdict())


if __name__ == "__main__":
    main()
