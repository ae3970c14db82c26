"""The moments of a run that a picture must mark, read from its tick records: where and when, and why.

Takeoff (the takeoff command), plan start (the first tick of each plan's reference), failsafe (the trip,
with its reason; a takeoff refused when the controller told the user the trip was one: the drone never left
the ground), land (a land command, with the transition's cause) and landed (the drone down). The
place is the flown position of that tick: the simulator's truth when the run has one, else the estimate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from controller.states import TAKEOFF_REFUSED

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
        refused = any(m.startswith(TAKEOFF_REFUSED) for m in record.get("messages", ()))
        named = {"trip": TAKEOFF_REFUSED if refused else "failsafe", "land": "land", "landed": "landed"}
        happened.extend(
            (named[t["event"]], t["cause"]) for t in record.get("transitions", ()) if t["event"] in named
        )
        found.extend(FlightEvent(kind, t_s, last_position, detail) for kind, detail in happened)
    return found
