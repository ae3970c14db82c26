"""The flight state machine is strict, guarded, and its documented diagram is the generated one."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from statemachine import State
from statemachine.exceptions import TransitionNotAllowed

from controller.states import Facts, FlightStateMachine, mermaid_diagram

DOC = Path(__file__).resolve().parents[1] / "docs" / "state-machine.md"


def test_that_the_happy_path_visits_the_five_main_states() -> None:
    m = FlightStateMachine()
    m.fire("start_capture", "detect")
    m.fire("finish_capture", "ok", Facts(plan_ready=True))
    m.fire("confirm_plan", "ok", Facts(takeoff_allowed=True))
    m.fire("land", "land")
    m.fire("landed", "on the ground")
    assert [t.target for t in m.history] == ["detecting", "confirm", "executing", "landing", "idle"]
    assert [t.cause for t in m.history][:2] == ["detect", "ok"]


def test_that_guards_send_a_rejected_plan_or_takeoff_back_to_idle() -> None:
    m = FlightStateMachine()
    m.fire("start_capture", "detect")
    assert m.fire("finish_capture", "too short", Facts(plan_ready=False)).target == "idle"
    m.fire("start_capture", "detect")
    m.fire("finish_capture", "ok", Facts(plan_ready=True))
    assert m.fire("confirm_plan", "battery low", Facts(takeoff_allowed=False)).target == "idle"


def test_that_an_event_without_a_transition_raises() -> None:
    m = FlightStateMachine()
    with pytest.raises(TransitionNotAllowed):
        m.fire("land", "land in idle")
    assert m.state_id == "idle"


def test_that_a_callback_or_a_transition_the_table_would_ignore_is_refused() -> None:
    with pytest.raises(TypeError, match="on_enter_detecting"):

        class Exploding(FlightStateMachine):
            def on_enter_detecting(self) -> None:
                raise RuntimeError("boom")

    with pytest.raises(TypeError, match="parked"):  # a new state (a transition from one of ours would change ours)

        class Parking(FlightStateMachine):
            parked = State("Parked")


def _at(state: str) -> FlightStateMachine:
    m = FlightStateMachine()
    m.current_state_value = state
    m.state_id = m._library_state_id = state
    return m


def test_that_the_table_takes_the_transition_the_library_would_on_every_state_event_and_facts() -> None:
    events = sorted(
        {str(event.id) for state in FlightStateMachine.states for t in state.transitions for event in t.events}
    )
    assert len(events) >= 12
    compared = 0
    for state in FlightStateMachine.states:
        allowed = {str(e.id) for e in _at(str(state.id)).allowed_events}
        for event in events:
            assert _at(str(state.id)).can(event) == (event in allowed), (state.id, event)
            for flags in itertools.product((False, True), repeat=3):
                facts = Facts(*flags)
                ours, library = _at(str(state.id)), _at(str(state.id))
                try:
                    library.send(event, facts=facts, cause="")
                    expected = str(next(iter(library.configuration)).id)
                except TransitionNotAllowed:
                    expected = "refused"
                try:
                    taken = ours.fire(event, "cause", facts)
                    got = ours.state_id
                    assert taken.target == got and taken.source == state.id and taken.event == event
                    assert str(next(iter(ours.configuration)).id) == got  # the library's view stays true
                except TransitionNotAllowed:
                    got = "refused"
                assert got == expected, (state.id, event, facts)
                compared += expected != "refused"
    assert compared > 50


def test_that_the_documented_diagram_matches_the_code() -> None:
    assert DOC.exists(), "docs/state-machine.md is missing: run `uv run python tools/make_docs.py`"
    assert mermaid_diagram() in DOC.read_text(encoding="utf-8"), (
        "docs/state-machine.md is out of date: run `uv run python tools/make_docs.py`"
    )


def test_that_every_way_out_of_a_capture_aloft_but_a_new_flight_or_landing_is_back_to_hover() -> None:
    def hovering() -> FlightStateMachine:
        m = FlightStateMachine()
        m.fire("start_capture", "detect")
        m.fire("finish_capture", "ok", Facts(plan_ready=True))
        m.fire("confirm_plan", "ok", Facts(takeoff_allowed=True))
        m.fire("plan_complete", "done")
        return m

    for events in (
        [("finish_capture", Facts(plan_ready=False))],
        [("discard_capture", None)],
        [("cancel", None)],
        [("finish_capture", Facts(plan_ready=True)), ("cancel", None)],
        [("finish_capture", Facts(plan_ready=True)), ("confirm_timeout", None)],
        [("finish_capture", Facts(plan_ready=True)), ("confirm_plan", Facts(flight_allowed=False))],
    ):
        m = hovering()
        assert m.fire("start_capture", "detect in hover").target == "capture_aloft"
        for event, facts in events:
            m.fire(event, event, facts)
        assert m.state_id == "hover", events
    m = hovering()
    m.fire("start_capture", "detect in hover")
    m.fire("finish_capture", "ok", Facts(plan_ready=True))
    assert m.fire("confirm_plan", "ok", Facts(flight_allowed=True)).target == "executing"
    for state_events in (["start_capture"], ["start_capture", "finish_capture"]):
        m = hovering()
        for event in state_events:
            m.fire(event, event, Facts(plan_ready=True))
        assert m.fire("land", "land").target == "landing"
        m = hovering()
        for event in state_events:
            m.fire(event, event, Facts(plan_ready=True))
        assert m.fire("trip", "battery").target == "failsafe"


def test_that_the_library_reads_the_state_that_fire_left_it_in() -> None:
    machine = FlightStateMachine()
    machine.fire("start_capture", "hand seen")
    machine.fire("finish_capture", "ok held", Facts(plan_ready=True))
    assert [str(s.id) for s in machine.configuration] == ["confirm"]  # the library's copy, brought up to date
    assert {str(e.id) for e in machine.allowed_events} >= {"confirm_plan", "cancel", "confirm_timeout"}
    machine.send("cancel", cause="")  # the library's own engine goes on from there
    assert [str(s.id) for s in machine.configuration] == ["idle"]
