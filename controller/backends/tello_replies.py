"""What a Tello's replies mean, judged against its state stream, and who brought the drone down.

A reply alone is weak evidence: replies get lost, doubled, arrive late for another command, or say
``error Already flying`` to a takeoff that did happen. The height in a fresh state packet is strong
evidence. ``judge_reply`` is the one place that turns (manoeuvre, reply, state) into a decision, and
it never lands the drone on paper while the state shows it in the air. ``LandingWitness`` watches the
state and the land commands that left this machine, and says at the end whether our ``land``, the
drone itself (15 s auto-land, battery) or nobody-knows brought it down.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Literal

from controller.backends.errors import BackendResult
from controller.messages import ON_GROUND_HEIGHT_M, FlightPhase

AIRBORNE_HEIGHT_M = 0.2  # state height above this: the drone is in the air whatever the replies said
TELLO_TAKEOFF_MIN_BATTERY_PCT = 10.0  # under this a Tello refuses takeoff (SDK guides; a real EDU at 5 %: 'error')
DESCENT_DROP_M = 0.05  # a height this far under the level it held is a descent (noise is ~1 cm)
LAND_CAUSE_WINDOW_S = 3.0  # a land sent this long before a descent began (or during it) caused it
INTERRUPTED = "(wait interrupted)"
LINK_ERROR_PREFIX = "link error:"

Manoeuvre = Literal["takeoff", "land"]


class ReplyKind(StrEnum):
    """One word for a reply."""

    OK = "ok"
    TIMEOUT = "timeout"
    INTERRUPTED = "interrupted"
    LINK_ERROR = "link_error"  # the datagram never left: no route, interface down
    MOTOR_STOP = "motor_stop"
    NOT_JOYSTICK = "not_joystick"
    ALREADY_FLYING = "already_flying"
    ERROR = "error"
    OTHER = "other"


def classify_reply(reply: str) -> ReplyKind:
    """The kind of a reply string (djitellopy's timeout text, our own link-error and interrupted markers)."""
    text = reply.strip().lower()
    if text == "ok":
        return ReplyKind.OK
    if reply == INTERRUPTED:
        return ReplyKind.INTERRUPTED
    if text.startswith(LINK_ERROR_PREFIX):
        return ReplyKind.LINK_ERROR
    if text.startswith("aborting") or "did not receive a response" in text:
        return ReplyKind.TIMEOUT
    if "motor stop" in text:
        return ReplyKind.MOTOR_STOP
    if "not joystick" in text:
        return ReplyKind.NOT_JOYSTICK
    if "already flying" in text:
        return ReplyKind.ALREADY_FLYING
    if text.startswith("error") or "decode error" in text:
        return ReplyKind.ERROR
    return ReplyKind.OTHER


@dataclass(frozen=True, slots=True)
class StateEvidence:
    """What the newest state packet says, if it is fresh enough to count."""

    height_m: float
    battery_pct: float

    @property
    def airborne(self) -> bool:
        return self.height_m > AIRBORNE_HEIGHT_M

    @property
    def on_ground(self) -> bool:
        return self.height_m <= ON_GROUND_HEIGHT_M


@dataclass(frozen=True, slots=True)
class ReplyVerdict:
    """What to do after one reply: set ``phase`` (None: leave it), ``retry`` the command, or give up with ``result``."""

    phase: FlightPhase | None
    retry: bool
    why: str
    result: BackendResult | None = None  # set when the command failed for good


def judge_reply(manoeuvre: Manoeuvre, reply: str, state: StateEvidence | None, *, last_try: bool) -> ReplyVerdict:
    """Decide what a takeoff's or a land's reply means, given fresh state (``state``) or none (None).

    Rules, safest first: the drone's height in fresh state wins over any reply; a drone that says it is
    flying is believed; a landing is never given up (it stays owed until the state shows the ground or,
    with no state at all, the drone says ``ok``); a takeoff refused by a drone that is on the ground,
    or refused for its battery, ends on the ground.
    """
    kind = classify_reply(reply)
    if manoeuvre == "takeoff":
        return _judge_takeoff(kind, reply, state, last_try)
    return _judge_land(kind, reply, state)


def _judge_takeoff(kind: ReplyKind, reply: str, state: StateEvidence | None, last_try: bool) -> ReplyVerdict:
    if state is not None and state.airborne:
        return ReplyVerdict(FlightPhase.FLYING, False, f"the state shows {state.height_m:.2f} m ({reply!r})")
    if kind is ReplyKind.ALREADY_FLYING:
        return ReplyVerdict(FlightPhase.FLYING, False, "the drone says it is already flying")
    if kind is ReplyKind.OK and state is None:
        return ReplyVerdict(FlightPhase.FLYING, False, "'ok' with no fresh state to contradict it")
    low_battery = state is not None and state.battery_pct < TELLO_TAKEOFF_MIN_BATTERY_PCT
    if kind is ReplyKind.MOTOR_STOP or (kind is ReplyKind.ERROR and low_battery):
        return ReplyVerdict(FlightPhase.LANDED, False, f"refused for the battery: {reply!r}", BackendResult.LOW_BATTERY)
    if not last_try:
        return ReplyVerdict(None, True, f"not taken yet: {reply!r}")
    if state is not None:  # on the ground, fresh: the takeoff did not happen
        unanswered = kind in (ReplyKind.TIMEOUT, ReplyKind.INTERRUPTED, ReplyKind.LINK_ERROR)
        result = BackendResult.TIMEOUT if unanswered else BackendResult.COMMAND_REFUSED
        return ReplyVerdict(FlightPhase.LANDED, False, f"still on the ground after {reply!r}", result)
    if kind in (ReplyKind.ERROR, ReplyKind.MOTOR_STOP, ReplyKind.NOT_JOYSTICK):
        return ReplyVerdict(FlightPhase.LANDED, False, f"refused: {reply!r}", BackendResult.COMMAND_REFUSED)
    # No state and no clear answer: it may be flying. Flying is the safe belief (the daemon will land it).
    return ReplyVerdict(FlightPhase.FLYING, False, f"no state and no clear reply ({reply!r}): assumed airborne",
                        BackendResult.TIMEOUT)  # fmt: skip


def _judge_land(kind: ReplyKind, reply: str, state: StateEvidence | None) -> ReplyVerdict:
    if state is not None and state.on_ground:
        return ReplyVerdict(FlightPhase.LANDED, False, f"the state shows the ground ({reply!r})")
    if kind is ReplyKind.OK and state is None:
        return ReplyVerdict(FlightPhase.LANDED, False, "'ok' with no fresh state to contradict it")
    where = "no fresh state" if state is None else f"the state shows {state.height_m:.2f} m"
    return ReplyVerdict(None, True, f"land still owed: {reply!r}, {where}")


class LandingWitness:
    """Who brought the drone down: ``command`` (our land), ``drone_auto_land``, ``emergency`` or ``unknown``.

    Fed every fresh state sample and every land that left this machine. A descent that reached the
    ground counts as ours if a land was sent between ``LAND_CAUSE_WINDOW_S`` before it began (the
    last sample within ``DESCENT_DROP_M`` of the highest level since) and the moment the ground was
    seen; otherwise the drone came down by itself. Heights only, no velocity: the sign of ``vgz`` is
    not something to bet a verdict on. Without a state showing the ground after the last time it was
    airborne, nobody knows. None: it never flew.
    """

    def __init__(self) -> None:
        self._flew = False
        self._airborne = False
        self._level_m = 0.0
        self._descent_start_s = 0.0
        self._land_sends_s: list[float] = []
        self._cause: str | None = None

    def land_sent(self, t_s: float) -> None:
        if self._airborne:
            self._land_sends_s.append(t_s)

    def emergency(self) -> None:
        if self._airborne:
            self._airborne = False
            self._cause = "emergency"

    def state(self, t_s: float, height_m: float) -> None:
        if height_m > AIRBORNE_HEIGHT_M and not self._airborne:  # a (new) flight: what came before is over
            self._land_sends_s.clear()
            self._cause = None
            self._flew = self._airborne = True
            self._level_m = 0.0
        if not self._airborne:
            return
        if height_m >= self._level_m - DESCENT_DROP_M:
            self._level_m = max(self._level_m, height_m)
            self._descent_start_s = t_s
        if height_m <= ON_GROUND_HEIGHT_M:
            began_s = self._descent_start_s
            ours = any(began_s - LAND_CAUSE_WINDOW_S <= sent_s <= t_s for sent_s in self._land_sends_s)
            self._cause = "command" if ours else "drone_auto_land"
            self._airborne = False
            self._land_sends_s.clear()

    @property
    def landed_by(self) -> str | None:
        if not self._flew:
            return None
        if self._airborne or self._cause is None:
            return "unknown"
        return self._cause
