"""The mock Tello's fault SPEC: parsing, errors that name the bad key, seeded dice."""

from __future__ import annotations

import pytest

from controller.errors import UsageError
from controller.sim.faults import FaultDice, FaultSpec, parse_fault_spec


def test_that_the_example_spec_of_the_issue_parses() -> None:
    spec = parse_fault_spec(
        "drop=0.1,duplicate=0.05,delay-ms=300,error-rate=0.05,state-stop-after-s=20,garbage=1,battery-sag=0.5"
    )
    assert spec == FaultSpec(
        drop=0.1, duplicate=0.05, delay_ms=300, error_rate=0.05, state_stop_after_s=20, garbage=1, battery_sag=0.5
    )
    assert parse_fault_spec(spec.describe()) == spec


@pytest.mark.parametrize("text", [None, "", "none", "  "])
def test_that_an_empty_spec_injects_nothing(text: str | None) -> None:
    assert not parse_fault_spec(text).active


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("dorp=0.1", "dorp"),
        ("drop", "drop"),
        ("drop=lots", "needs a number"),
        ("drop=1.5", "probability"),
        ("delay-ms=-3", ">= 0"),
        ("garbage=1.5", "packet count"),
        ("battery-pct=150", "percentage"),
        ("drop=nan", ">= 0"),
        ("garbage=inf", "finite"),  # was an internal error (OverflowError)
        ("stall-every-s=inf,stall-ms=inf", "finite"),  # was an internal error (ZeroDivisionError)
        ("link-delay-ms=inf", "finite"),
        ("drop=0.1,drop=0.2", "drop is given twice"),  # was the last one, silently
    ],
)
def test_that_a_bad_spec_is_a_usage_error_naming_the_problem(text: str, needle: str) -> None:
    with pytest.raises(UsageError) as caught:
        parse_fault_spec(text)
    assert needle in str(caught.value)
    assert caught.value.exit_code == 2


def test_that_the_dice_repeat_with_a_seed_and_hit_at_the_asked_rate() -> None:
    spec = FaultSpec(drop=0.2)
    first, second = FaultDice(spec, seed=5), FaultDice(spec, seed=5)
    draws_a = [first.drop_reply() for _ in range(2000)]
    draws_b = [second.drop_reply() for _ in range(2000)]
    assert draws_a == draws_b
    assert 0.16 < sum(draws_a) / len(draws_a) < 0.24
    assert first.injected == {"drop_reply": sum(draws_a)}


def test_that_one_channels_draws_do_not_shift_anothers() -> None:
    spec = FaultSpec(drop=0.5, duplicate=0.5)
    quiet, busy = FaultDice(spec, seed=9), FaultDice(spec, seed=9)
    for _ in range(50):
        busy.duplicate_reply()
    assert [quiet.drop_state() for _ in range(100)] == [busy.drop_state() for _ in range(100)]


def test_that_no_faults_never_hit() -> None:
    dice = FaultDice(FaultSpec(), seed=1)
    assert not any(dice.drop_reply() or dice.duplicate_reply() or dice.refuse_command() for _ in range(500))
    assert dice.total_injected == 0
