"""The flight controller with fake telemetry: what it commands when the drone is not where the machine thinks.

A drone found in the air while the machine is on the ground; the post-takeoff climb (its bounds, its hover under
stale telemetry, its target); a takeoff after an interrupt; a second takeoff's flight volume.
"""

from __future__ import annotations

from planning_paths import shape

from controller.flight.controller import Action, FlightController, TickOutput
from controller.flight.safety import Guard
from controller.messages import Command, FlightPhase, GestureReading, HandReading, Telemetry
from controller.planning.planner import make_plan
from controller.profile import Profile

PROFILE = Profile()
DT_S = 0.05


def flying(t_s: float, height_m: float = 1.0, battery_pct: float = 80.0) -> Telemetry:
    return Telemetry(t_s=t_s, phase=FlightPhase.FLYING, height_m=height_m, battery_pct=battery_pct)


def landed(t_s: float) -> Telemetry:
    return Telemetry(t_s=t_s, phase=FlightPhase.LANDED, height_m=0.0, battery_pct=80.0)


class DetectAt:
    """Gestures: the detect command starts at ``start_s`` and is held on."""

    def __init__(self, start_s: float) -> None:
        self.start_s = start_s

    def update(self, t_s: float, hand: HandReading | None) -> GestureReading:
        if t_s < self.start_s:
            return GestureReading(t_s=t_s)
        return GestureReading(t_s=t_s, command=Command.DETECT, command_started=abs(t_s - self.start_s) < 1e-9)


def events(out: TickOutput) -> list[tuple[str, str, str]]:
    return [(t.event, t.source, t.target) for t in out.transitions]


def test_that_a_drone_found_flying_while_idle_is_landed_by_the_failsafe_and_the_run_ends_once_down() -> None:
    """Connected to a drone already in the air (the Tello's and the ROS backend's phase is then `flying`)."""
    c = FlightController(PROFILE)
    out = c.tick(0.0, None, flying(0.0))
    assert out.command.action is Action.LAND, out.verdict.reasons
    assert events(out) == [("found_airborne", "idle", "failsafe")] and out.verdict.holds(Guard.FOUND_AIRBORNE)
    assert any("although the run believed it on the ground" in m for m in out.messages)
    out = c.tick(DT_S, None, flying(DT_S))
    assert out.command.action is Action.NONE and out.state == "failsafe"  # the landing monitor waits for it
    out = c.tick(2 * DT_S, None, landed(2 * DT_S))
    assert out.finished and out.exit_reason == "failsafe" and out.state == "idle"


def test_that_an_interrupt_with_a_drone_found_flying_lands_it_and_exits_as_interrupted() -> None:
    """Ctrl-C gave "exiting once landed" and nothing landed it: the Tello flew on to its auto-land."""
    c = FlightController(PROFILE)
    for k in range(3):
        assert c.tick(k * DT_S, None, landed(k * DT_S)).command.action is Action.NONE
    out = c.tick(3 * DT_S, None, flying(3 * DT_S), interrupts=1)
    assert out.command.action is Action.LAND and out.state == "failsafe"
    out = c.tick(4 * DT_S, None, landed(4 * DT_S), interrupts=1)
    assert out.finished and out.exit_reason == "interrupted"


def test_that_a_drone_back_in_the_air_after_a_landing_judged_over_is_landed_again_even_while_drawing() -> None:
    """The backend flips to `flying` when fresh state shows the drone up after a late `ok` was taken as the land's:
    the machine has gone to idle (here: on to detecting), and the drone is landed from there."""
    c = FlightController(PROFILE, DetectAt(0.1))
    out = c.tick(0.0, None, landed(0.0))
    out = c.tick(0.1, None, landed(0.1))
    assert out.state == "detecting"
    out = c.tick(0.15, None, flying(0.15, height_m=0.9))
    assert out.command.action is Action.LAND and events(out) == [("found_airborne", "detecting", "failsafe")]


def test_that_stale_telemetry_showing_flight_in_idle_is_not_a_drone_found_airborne() -> None:
    """After a landing assumed over (no state for land_timeout_s) the last state still says flying: it proves nothing,
    and the run may end on the ground (no failsafe loop)."""
    c = FlightController(PROFILE)
    out = c.tick(5.0, None, flying(0.0))
    assert out.command.action is Action.NONE and not out.verdict.holds(Guard.FOUND_AIRBORNE)


def test_that_a_saved_plan_is_not_flown_when_the_drone_is_found_in_the_air() -> None:
    c = FlightController(PROFILE, saved_plan=make_plan(shape("circle"), PROFILE))
    out = c.tick(0.0, None, flying(0.0))
    assert out.command.action is Action.LAND and "saved plan not flown: the drone was found in the air" in out.messages
    t_s, actions = 0.0, []
    for _ in range(5):
        t_s += DT_S
        out = c.tick(t_s, None, landed(t_s))
        actions.append(out.command.action)
        if out.finished:
            break
    assert Action.TAKEOFF not in actions and out.finished and out.exit_reason == "failsafe"
