"""The moments of a run that a picture must mark, read from its tick records: where and when, and why.

Takeoff (the takeoff command), plan start (the first tick of each plan's reference), failsafe (the trip,
with its reason; a takeoff refused when the controller told the user the trip was one: the drone never left
the ground), land (a land command, with the transition's cause) and landed (the drone down). The
place is the flown position of that tick: the simulator's truth when the run has one, else the estimate.
The state each tick is shown as (``shown_states``) tells a refused takeoff apart from a failsafe the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from controller.states import AIRBORNE_STATES, TAKEOFF_REFUSED

EVENT_KINDS = ("takeoff", "plan start", "failsafe", TAKEOFF_REFUSED, "land", "landed")


@dataclass(frozen=True, slots=True)
class FlightEvent:
    kind: str  # one of EVENT_KINDS
    t_s: float
    position_m: tuple[float, float, float] | None  # None when nothing was known of the position
    detail: str  # the reason or cause, as the controller logged it


def flown_key(records: Sequence[dict[str, Any]]) -> str:
    """``truth_m`` when the run has the simulator's truth, else ``estimate_m``."""
    return "truth_m" if any(r.get("truth_m") is not None for r in records) else "estimate_m"


def flight_events(records: Sequence[dict[str, Any]]) -> list[FlightEvent]:
    """Every marked moment of a run, in time order."""
    key = flown_key(records)
    found: list[FlightEvent] = []
    last_position: tuple[float, float, float] | None = None
    referenced = False
    for record in records:
        position = record.get(key)
        if position is not None:
            last_position = (float(position[0]), float(position[1]), float(position[2]))
        t_s = float(record["t_s"])
        causes = {t["event"]: t["cause"] for t in record.get("transitions", ())}
        happened: list[tuple[str, str]] = []
        if record.get("action") == "takeoff":
            happened.append(("takeoff", causes.get("confirm_plan", "takeoff")))
        has_reference = record.get("reference_m") is not None
        if has_reference and not referenced:
            happened.append(("plan start", causes.get("confirm_plan", "the tracker took over")))
        referenced = has_reference
        named = {"trip": TAKEOFF_REFUSED if _told_refused(record) else "failsafe", "land": "land", "landed": "landed"}
        happened.extend((named[t["event"]], t["cause"]) for t in record.get("transitions", ()) if t["event"] in named)
        found.extend(FlightEvent(kind, t_s, last_position, detail) for kind, detail in happened)
    return found


def _told_refused(record: dict[str, Any]) -> bool:
    """The controller told the user this tick's trip was a takeoff refused (the drone never left the ground)."""
    return any(m.startswith(TAKEOFF_REFUSED) for m in record.get("messages", ()))


def shown_states(records: Sequence[dict[str, Any]]) -> list[str]:
    """The state each tick is shown as: the logged one, except a takeoff refused, shown as ``takeoff refused``
    from its takeoff command until the drone is back on the ground rather than as ``executing`` and
    ``failsafe``: it never left the ground (the summary's ``took_off`` false, the exit-1 "takeoff refused")."""
    shown = [str(r["state"]) for r in records]
    attempt: int | None = None  # the tick of the latest takeoff command
    for k, record in enumerate(records):
        if record.get("action") == "takeoff":
            attempt = k
        tripped = any(t["event"] == "trip" for t in record.get("transitions", ()))
        if tripped and _told_refused(record):
            end = k
            while end < len(records) and records[end]["state"] in AIRBORNE_STATES:
                end += 1
            start = k if attempt is None else attempt
            shown[start:end] = [TAKEOFF_REFUSED] * (end - start)
            attempt = None
    return shown
