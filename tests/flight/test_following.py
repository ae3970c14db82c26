"""The following guard inside the safety supervisor: a drone that stops following hovers, then lands."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from controller.flight.safety import Failsafe, SafetyInputs, SafetySupervisor
from controller.messages import FlightPhase, Telemetry
from controller.profile import Profile

PROFILE = Profile()
S = PROFILE.safety
TICK_S = 0.05


def fly(
    supervisor: SafetySupervisor,
    commanded: tuple[float, float, float] | Callable[[float], tuple[float, float, float]],
    measured: tuple[float, float, float],
    duration_s: float,
    t0_s: float = 0.0,
    reference_speed_mps: float = 0.0,
    response: Callable[[float], tuple[float, float, float]] | None = None,
    tracking: bool = True,
) -> list[tuple[float, Failsafe, str]]:
    """Tick the supervisor at 20 Hz with telemetry at 10 Hz; the estimate integrates the measured velocity.

    ``commanded`` may change with the time since ``t0_s``; ``response``: what the commands should produce
    then (the estimator's model), None when unknown; ``tracking``: a plan is flown (its reference given).
    """
    out = []
    estimate = np.array([0.0, 0.0, 1.0])
    for k in range(round(duration_s / TICK_S)):
        t_s = t0_s + k * TICK_S
        telemetry_s = round(t_s, 1) if round(t_s, 1) <= t_s else t_s - 0.05
        estimate = estimate + np.array(measured) * TICK_S
        reference = np.array([0.0, reference_speed_mps * (t_s - t0_s), 1.0])
        telemetry = Telemetry(t_s=telemetry_s, phase=FlightPhase.FLYING, height_m=1.0, velocity_mps=measured,
                              battery_pct=80.0)  # fmt: skip
        command = commanded(t_s - t0_s) if callable(commanded) else commanded
        expected = None if response is None else np.array(response(telemetry_s - t0_s))
        verdict = supervisor.update(
            t_s,
            SafetyInputs(airborne=True, telemetry=telemetry, estimate_m=estimate, last_command_s=t_s,
                         reference_m=reference if tracking else None, commanded_mps=np.array(command),
                         expected_mps=expected),
        )  # fmt: skip
        out.append((t_s, verdict.level, verdict.reason))
    return out


def first(levels: list[tuple[float, Failsafe, str]], level: Failsafe) -> tuple[float, str]:
    return next((t, why) for t, got, why in levels if got is level)


def supervisor() -> SafetySupervisor:
    return SafetySupervisor(S, PROFILE.flight_volume)


def test_that_a_drone_that_follows_raises_nothing() -> None:
    levels = fly(supervisor(), (0.0, 0.3, 0.0), (0.0, 0.3 * 0.78, 0.0), 4.0, reference_speed_mps=0.3 * 0.78)
    assert all(level is Failsafe.NONE for _, level, _ in levels)


def test_that_a_drone_ignoring_rc_hovers_then_lands_with_the_reason() -> None:
    levels = fly(supervisor(), (0.0, 0.5, 0.0), (0.0, 0.0, 0.0), 6.0)
    hover_s, why = first(levels, Failsafe.HOVER)
    land_s, _ = first(levels, Failsafe.LAND)
    assert hover_s == pytest.approx(S.following_hold_s, abs=0.1)
    assert land_s - hover_s == pytest.approx(S.following_hover_s, abs=0.1)
    assert "not following commands" in why and "0.50 m/s commanded" in why


def test_that_the_trip_is_latched_after_the_hover_stops_the_command() -> None:
    s = supervisor()
    fly(s, (0.0, 0.5, 0.0), (0.0, 0.0, 0.0), 2.0)
    levels = fly(s, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 2.0, t0_s=2.0)
    assert levels[-1][1] is Failsafe.LAND and "not following" in levels[-1][2]


def test_that_a_drone_drifting_off_the_plan_lands() -> None:
    # it moves, just not where the plan goes (0.2 m/s sideways while the plan goes forward at 0.3)
    levels = fly(supervisor(), (0.0, 0.3, 0.0), (0.2, 0.0, 0.0), 8.0, reference_speed_mps=0.3)
    _, why = first(levels, Failsafe.HOVER)
    assert "not following the plan" in why


def test_that_a_reversed_axis_is_caught_as_a_wrong_sign() -> None:
    levels = fly(supervisor(), (0.0, 0.3, 0.0), (0.0, -0.25, 0.0), 6.0)
    hover_s, why = first(levels, Failsafe.HOVER)
    assert "forward velocity opposes the command" in why and "velocity_signs" in why
    assert hover_s <= S.following_window_s + 0.1


def test_that_landing_resets_the_guard_for_the_next_flight() -> None:
    s = supervisor()
    fly(s, (0.0, 0.5, 0.0), (0.0, 0.0, 0.0), 3.0)
    s.update(3.1, SafetyInputs(airborne=False, telemetry=None))
    levels = fly(s, (0.0, 0.3, 0.0), (0.0, 0.3, 0.0), 3.0, t0_s=4.0, reference_speed_mps=0.3)
    assert all(level is Failsafe.NONE for _, level, _ in levels)


def hop(t_s: float) -> tuple[float, float, float]:
    """Commands like the identification hop's on the forward axis: out for a second, back for a second."""
    return (0.0, 0.2 if t_s % 2.0 < 1.0 else -0.2, 0.0)


def hop_response(t_s: float) -> tuple[float, float, float]:
    return tuple(0.78 * v for v in hop(t_s))  # type: ignore[return-value]


def test_that_a_drone_flying_off_during_the_identification_hop_is_judged_by_its_commands_response() -> None:
    """Out-and-back commands hide a drone flying steadily forward from the other checks (its estimate follows
    the reports, the correlation is near 0); the response the commands should produce does not."""
    disobeying = (0.0, 0.3, 0.0)
    unjudged = fly(supervisor(), hop, disobeying, 2.5)
    assert all(level is Failsafe.NONE for _, level, _ in unjudged)  # the gap: nothing within 2.5 s
    judged = fly(supervisor(), hop, disobeying, 2.5, response=hop_response)
    hover_s, why = first(judged, Failsafe.HOVER)
    # Out, 0.3 reported against 0.16 expected is within the cell and 0.1 (a drone may be that much faster than
    # its prior); back, against -0.16 expected, it is off at once: caught one hold after the turn.
    assert hover_s == pytest.approx(1.0 + S.following_velocity_hold_s, abs=0.1)
    assert "not following the commands" in why and "forward velocity 0.30 m/s reported" in why


def test_that_a_drone_flying_its_commands_response_is_not_judged_off_it() -> None:
    reported = lambda t_s: tuple(round(10 * v) / 10 for v in hop_response(t_s))  # noqa: E731
    levels = []
    s = supervisor()
    for k in range(60):  # the reports' own rounding (0.16 reported 0.2) is no fault
        t_s = 0.05 * k
        levels += fly(s, hop, reported(t_s), TICK_S, t0_s=t_s, response=lambda _, t=t_s: hop_response(t))
    assert all(level is Failsafe.NONE for _, level, _ in levels)


def test_that_the_response_is_judged_only_while_a_plan_is_flown() -> None:
    """Hovering or drawing aloft a push is the geofence's (and the estimate's) business, not a fault."""
    levels = fly(supervisor(), (0.0, 0.0, 0.0), (0.3, 0.0, 0.0), 2.0, response=lambda _: (0.0, 0.0, 0.0),
                 tracking=False)  # fmt: skip
    assert all(level is Failsafe.NONE for _, level, _ in levels)


def test_that_a_response_of_the_wrong_sign_names_the_axis_setting() -> None:
    levels = fly(supervisor(), (0.0, 0.3, 0.0), (0.0, -0.25, 0.0), 2.0, response=lambda _: (0.0, 0.234, 0.0))
    hover_s, why = first(levels, Failsafe.HOVER)
    assert hover_s == pytest.approx(S.following_velocity_hold_s, abs=0.1)
    assert "it opposes them" in why and "velocity_signs" in why
