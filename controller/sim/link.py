"""The mock Tello's Wi-Fi: datagrams late, bunched and held in stalls, in order, as a busy link delivers them.

A real Tello's link is an access point on the drone; on a busy channel (other networks, a laptop that
scans, a loaded host that reads its socket late) datagrams are not only lost but late: a steady
latency, jitter on top, and stalls of a few hundred milliseconds after which everything held arrives
at once (802.11 retries each frame in order, so a late datagram holds up the ones behind it; UDP on one
hop is not reordered). ``Link`` is one direction of that (commands to the drone, or replies and state
packets from it, in the order they were sent): ``pass_on(deliver)`` runs ``deliver`` when the datagram
arrives. Both directions share one ``StallSchedule``, since a stall is the channel's, not one direction's.

The faults (``controller.sim.faults``): ``link-delay-ms``, ``jitter-ms``, ``stall-every-s`` with
``stall-ms``. Times are on the real clock (the link's thread waits in real time).
"""

from __future__ import annotations

import random
import threading
from collections import deque
from collections.abc import Callable

from controller.clock import Clock
from controller.sim.faults import FaultDice, FaultSpec


class StallSchedule:
    """When the channel stalls: ``stall_ms`` long, starting at exponential intervals of mean ``stall_every_s``."""

    def __init__(self, spec: FaultSpec, dice: FaultDice, seed: int | None, start_s: float) -> None:
        self._dice = dice
        self._length_s = spec.stall_ms / 1000.0
        self._mean_gap_s = spec.stall_every_s
        self._rng = random.Random(f"{seed}/stall" if seed is not None else None)
        self._lock = threading.Lock()
        self._start_s = self._end_s = start_s
        self._counted = False
        if self.active:
            self._next(start_s)

    @property
    def active(self) -> bool:
        return self._length_s > 0.0 and self._mean_gap_s > 0.0

    def _next(self, after_s: float) -> None:
        self._start_s = after_s + self._rng.expovariate(1.0 / self._mean_gap_s)
        self._end_s = self._start_s + self._length_s
        self._counted = False

    def held_until_s(self, sent_s: float) -> float:
        """The earliest time a datagram sent at ``sent_s`` can get through (its own time when no stall holds it)."""
        if not self.active:
            return sent_s
        with self._lock:
            while sent_s >= self._end_s:
                self._next(self._end_s)
            if sent_s < self._start_s:
                return sent_s
            if not self._counted:
                self._counted = True
                self._dice.count("stall")  # once per stall that held a datagram
            return self._end_s


class Link:
    """One direction of the link: ``pass_on(deliver)`` calls ``deliver()`` when the datagram gets through."""

    def __init__(self, name: str, spec: FaultSpec, dice: FaultDice, stalls: StallSchedule, clock: Clock) -> None:
        self.name = name
        self._delay_s = spec.link_delay_ms / 1000.0
        self._jitter_s = spec.jitter_ms / 1000.0
        self._dice = dice
        self._stalls = stalls
        self._clock = clock
        self._queue: deque[tuple[float, Callable[[], None]]] = deque()
        self._last_arrival_s = -float("inf")
        self._ready = threading.Condition()
        self._closed = False
        self._thread: threading.Thread | None = None

    @property
    def active(self) -> bool:
        return self._delay_s > 0.0 or self._jitter_s > 0.0 or self._stalls.active

    def start(self) -> None:
        if self.active:
            self._thread = threading.Thread(target=self._run, name=f"mock-tello-link-{self.name}", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        with self._ready:
            self._closed = True
            self._ready.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def pass_on(self, deliver: Callable[[], None]) -> None:
        """Deliver now (no link faults) or when the link lets the datagram through, after every one before it."""
        if not self.active:
            deliver()
            return
        sent_s = self._clock.now_s()
        jitter_s = self._dice.uniform(f"jitter_{self.name}", self._jitter_s)
        arrival_s = self._stalls.held_until_s(sent_s) + self._delay_s + jitter_s
        with self._ready:
            arrival_s = max(arrival_s, self._last_arrival_s)  # in order: a held datagram holds up the next
            self._last_arrival_s = arrival_s
            self._queue.append((arrival_s, deliver))
            self._ready.notify()

    def _run(self) -> None:
        while True:
            with self._ready:
                while not self._closed and not self._queue:
                    self._ready.wait()
                if self._closed:
                    return
                arrival_s, deliver = self._queue[0]
                wait_s = arrival_s - self._clock.now_s()
                if wait_s > 0.0:
                    self._ready.wait(wait_s)  # woken early by a new datagram: it queues behind; look again
                    continue
                self._queue.popleft()
            self._dice.count(f"late_{self.name}")  # datagrams the link held back, per direction
            deliver()
