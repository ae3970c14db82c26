"""The flight state machine is strict, guarded, and its documented diagram is the generated one."""

from __future__ import annotations

from pathlib import Path

import pytest
from statemachine.exceptions import TransitionNotAllowed

from controller.flight.statemachine import Facts, FlightStateMachine, mermaid_diagram

DOC = Path(__file__).resolve().parents[2] / "docs" / "state-machine.md"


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


def test_that_an_exception_in_a_callback_is_not_swallowed() -> None:
    class Exploding(FlightStateMachine):
        def on_enter_detecting(self) -> None:
            raise RuntimeError("boom")

    m = Exploding()
    with pytest.raises(RuntimeError, match="boom"):
        m.fire("start_capture", "detect")


def test_that_the_documented_diagram_matches_the_code() -> None:
    assert DOC.exists(), "docs/state-machine.md is missing: run `uv run python tools/make_docs.py`"
    assert mermaid_diagram() in DOC.read_text(encoding="utf-8"), (
        "docs/state-machine.md is out of date: run `uv run python tools/make_docs.py`"
    )
