"""The flight state machine: every state, named event and guard of the controller, in one place.

A base module, below the loop that drives the machine (controller/flight/) and the views and reports
that read its states from the flight log (``STATE_TRAITS``: what each state means), so that all of them
import it and none imports the loop (tests/test_layers.py).

States, events and guards are declared with python-statemachine (its checks of the declarations, its
diagram). Transitions are taken from ``WAYS``, a table compiled from those declarations, because the
library's engine costs about 0.13 ms per transition (0.5-1 ms on a cold tick: the slowest ticks of a
flight). Strict all the same: an event with no transition from the current state raises
``TransitionNotAllowed``, and a subclass may not add callbacks that would never run. Guards read a
``Facts`` value passed with each event, so the machine holds no hidden inputs. docs/state-machine.md
shows the diagram generated from this class (tests keep it in sync).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from statemachine import State, StateMachine
from statemachine.exceptions import TransitionNotAllowed
from statemachine.transition_list import TransitionList

_CALLBACK_PREFIXES = ("on_", "before_", "after_", "enter_", "exit_")  # the library's naming conventions


@dataclass(frozen=True, slots=True)
class Facts:
    """What the guards may look at when an event is sent."""

    plan_ready: bool = False  # a valid flight plan was made from the captured path
    takeoff_allowed: bool = False  # battery above the takeoff minimum and telemetry fresh
    flight_allowed: bool = False  # airborne: the same battery minimum and fresh telemetry for a new plan


@dataclass(frozen=True, slots=True)
class Transition:
    """One transition taken: for the flight log."""

    event: str
    source: str
    target: str
    cause: str


class FlightStateMachine(StateMachine):
    """idle -> detecting -> confirm -> executing -> landing, with an airborne hover and a failsafe.

    From hover the user can draw the next path without landing: capture_aloft and confirm_aloft are
    detecting and confirm with the drone holding its position in the air; every way out of them
    that is not a new flight leads back to hover (or down).
    """

    idle = State("Idle", initial=True)
    detecting = State("Detecting")
    confirm = State("Confirm")
    executing = State("Executing")
    hover = State("Hover")
    capture_aloft = State("Capture aloft")
    confirm_aloft = State("Confirm aloft")
    landing = State("Landing")
    failsafe = State("Failsafe")

    start_capture = idle.to(detecting) | hover.to(capture_aloft)
    # A saved plan (``handpilot fly``), confirmed on the command line: straight to the takeoff, or refused.
    fly_saved_plan = idle.to(executing, cond="takeoff_allowed") | idle.to(idle)
    finish_capture = (
        detecting.to(confirm, cond="plan_ready")
        | detecting.to(idle)
        | capture_aloft.to(confirm_aloft, cond="plan_ready")
        | capture_aloft.to(hover)
    )
    discard_capture = detecting.to(idle) | capture_aloft.to(hover)
    cancel = detecting.to(idle) | confirm.to(idle) | capture_aloft.to(hover) | confirm_aloft.to(hover)
    confirm_plan = (
        confirm.to(executing, cond="takeoff_allowed")
        | confirm.to(idle)
        | confirm_aloft.to(executing, cond="flight_allowed")
        | confirm_aloft.to(hover)
    )
    confirm_timeout = confirm.to(idle) | confirm_aloft.to(hover)
    plan_complete = executing.to(hover)
    halt = executing.to(hover)
    land = executing.to(landing) | hover.to(landing) | capture_aloft.to(landing) | confirm_aloft.to(landing)
    landed = landing.to(idle) | failsafe.to(idle)
    trip = (
        executing.to(failsafe)
        | hover.to(failsafe)
        | capture_aloft.to(failsafe)
        | confirm_aloft.to(failsafe)
        | landing.to(failsafe)
    )
    # Fresh telemetry shows the drone in the air while the machine is on the ground (connected to a drone already
    # flying, or a landing judged over that was not): the failsafe lands it from there.
    found_airborne = idle.to(failsafe) | detecting.to(failsafe) | confirm.to(failsafe)

    def __init__(self) -> None:
        self.history: list[Transition] = []
        # ``state_id``: the current state, written by ``fire`` only (a plain attribute: the tick reads it three
        # times); ``_library_state_id``: the state the library's own copy was last brought to ("" while it places itself).
        self.state_id = self._library_state_id = ""
        super().__init__()
        (initial,) = StateMachine.configuration.fget(self)  # type: ignore[attr-defined]  # a property (mypy: overloads)
        self.state_id = self._library_state_id = str(initial.id)

    @property
    def configuration(self) -> Any:
        """The library's view of the current state, brought up to date when read.

        ``fire`` leaves the library's copy behind: writing it costs only a few microseconds when the
        library's code is warm, but about 0.5 ms on a cold transition tick, and only readers need it.
        """
        if self._library_state_id != self.state_id:
            StateMachine.current_state_value.fset(self, self.state_id)  # type: ignore[attr-defined]  # a property
            self._library_state_id = self.state_id
        return StateMachine.configuration.fget(self)  # type: ignore[attr-defined]  # a property (mypy: overloads)

    @configuration.setter
    def configuration(self, value: Any) -> None:
        StateMachine.configuration.fset(self, value)  # type: ignore[attr-defined]  # a property (mypy: overloads)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """A subclass may add neither the library's callbacks nor states or transitions: ``fire`` takes
        transitions from the table compiled from this class and would never run or take them (per-state work
        belongs to the controller's table keyed by state)."""
        super().__init_subclass__(**kwargs)
        added = [
            name
            for name, value in vars(cls).items()
            if name.startswith(_CALLBACK_PREFIXES) or isinstance(value, State | TransitionList)
        ]
        if added:
            raise TypeError(f"{cls.__name__} defines {', '.join(added)}: FlightStateMachine's table would ignore them")

    # Guards, called with the ``Facts`` sent with the event.
    def plan_ready(self, facts: Facts) -> bool:
        return facts.plan_ready

    def takeoff_allowed(self, facts: Facts) -> bool:
        return facts.takeoff_allowed

    def flight_allowed(self, facts: Facts) -> bool:
        return facts.flight_allowed

    @property
    def traits(self) -> StateTraits:
        return STATE_TRAITS[self.state_id]

    def fire(self, event: str, cause: str, facts: Facts | None = None) -> Transition:
        """Take ``event``'s transition from here (strict: ``TransitionNotAllowed`` when it has none) and return it.

        The transition comes from ``WAYS``, compiled from the declarations above, not from the library's
        engine: the same choice (the first transition whose guards all pass), at a hundredth of the cost on
        the tick that takes it (tests/test_states.py checks the two agree on every state, event and facts).
        """
        facts = facts or NO_FACTS
        for way in WAYS.get((self.state_id, event), ()):
            if all(getattr(self, guard)(facts) for guard in way.guards):
                break
        else:
            raise TransitionNotAllowed(getattr(type(self), event, None), self.configuration)
        transition = Transition(event=event, source=self.state_id, target=way.target, cause=cause)
        self.state_id = way.target  # the library's own copy follows when read (``configuration``)
        self.history.append(transition)
        return transition

    def can(self, event: str) -> bool:
        """Whether ``event`` has a transition from the current state (guards not evaluated)."""
        return (self.state_id, event) in WAYS


@dataclass(frozen=True, slots=True)
class Way:
    """One declared transition out of a state on an event: where it leads, and the guards it needs."""

    target: str
    guards: tuple[str, ...]


def compile_ways(machine: type[StateMachine]) -> dict[tuple[str, str], tuple[Way, ...]]:
    """(state, event) -> the event's transitions from that state, in declaration order (the library's order)."""
    ways: dict[tuple[str, str], list[Way]] = {}
    for state in machine.states:
        for transition in state.transitions:
            guards = tuple(str(spec) for spec in transition.cond)
            for event in transition.events:
                ways.setdefault((str(state.id), str(event.id)), []).append(Way(str(transition.target.id), guards))
    return {key: tuple(found) for key, found in ways.items()}


NO_FACTS = Facts()
WAYS = compile_ways(FlightStateMachine)


@dataclass(frozen=True, slots=True)
class StateTraits:
    """What a state means for the drone: the one table the controller and the flight log read."""

    airborne: bool = False  # the drone may be in the air
    flying: bool = False  # in the air under our control: a hover keeps the link alive, a land can be sent
    capturing: bool = False  # a path is being drawn
    confirming: bool = False  # a plan waits for the second ok
    landing: bool = False  # a land (or emergency) was sent: the landing monitor decides when it is over


STATE_TRAITS: dict[str, StateTraits] = {
    FlightStateMachine.idle.id: StateTraits(),
    FlightStateMachine.detecting.id: StateTraits(capturing=True),
    FlightStateMachine.confirm.id: StateTraits(confirming=True),
    FlightStateMachine.executing.id: StateTraits(airborne=True, flying=True),
    FlightStateMachine.hover.id: StateTraits(airborne=True, flying=True),
    FlightStateMachine.capture_aloft.id: StateTraits(airborne=True, flying=True, capturing=True),
    FlightStateMachine.confirm_aloft.id: StateTraits(airborne=True, flying=True, confirming=True),
    FlightStateMachine.landing.id: StateTraits(airborne=True, landing=True),
    FlightStateMachine.failsafe.id: StateTraits(airborne=True, landing=True),
}
AIRBORNE_STATES = frozenset(state for state, traits in STATE_TRAITS.items() if traits.airborne)
MAIN_STATES = ("idle", "detecting", "confirm", "executing", "landing")
# Exit reasons of a run that ends on the ground because the takeoff was refused (exit 1); each starts with the first.
# Refused by our own check, or by the drone: a failsafe that trips during a takeoff the drone never rose from
# (it refused, or never answered) lands it all the same, yet ends the run as refused, not as a landing. What the
# controller then tells the user (and the flight log's ``messages`` keeps) starts with it too, so the report says so.
TAKEOFF_REFUSED = "takeoff refused"
TAKEOFF_REFUSED_BATTERY_LOW = "takeoff refused: battery low"


def mermaid_diagram() -> str:
    """The state diagram as mermaid text, generated from the class (no active-state styling)."""
    text = f"{FlightStateMachine():mermaid}"
    lines = [line for line in text.splitlines() if "classDef" not in line and ":::" not in line]
    return "\n".join(lines).rstrip() + "\n"
