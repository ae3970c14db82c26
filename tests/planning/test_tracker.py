"""Closed-loop tracking on the simulated Tello (gain 0.78, lag, dm/s telemetry) against the seed's open loop.

Every flight goes through the daemon's one loop (a saved plan as the source), and errors are measured
against the simulator's truth, never the tracker's estimate.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
import pytest
from planning_paths import seed_file, shape

from controller.backends.sim import SimBackend
from controller.choices import SpeedReportRounding
from controller.clock import FakeClock
from controller.errors import UsageError
from controller.flight.daemon import EXIT_FAILSAFE, run_daemon
from controller.flight.flight_score import FlightScore, FlownPath
from controller.flight.fly import NoHandFeed
from controller.messages import FlightPhase, FlightPlan, Telemetry
from controller.planning.estimator import flight_estimator
from controller.planning.identifier import PlantModel
from controller.planning.planner import make_plan
from controller.planning.seed_paths import SEED_THESIS_FILES, load_seed_trajectory
from controller.planning.tracker import ClosedLoopTracker, make_tracker, tracked_plans
from controller.profile import ControlProfile, Profile, SimProfile


def fly(
    plan: FlightPlan, controller: str, seed: int = 1, sim: SimProfile | None = None
) -> tuple[FlownPath, FlightScore]:
    profile = Profile()
    clock = FakeClock()
    backend = SimBackend(sim or profile.backend.sim, clock, seed=seed)
    summary = run_daemon(profile, NoHandFeed(), backend, clock, saved_plan=plan, tracker_kind=controller)
    assert summary.exit_code == 0, summary.exit_reason
    assert summary.flown is not None and summary.score is not None
    return summary.flown, summary.score


def fly_identified(plan: FlightPlan, sim: SimProfile) -> tuple[FlightScore, dict[str, Any]]:
    """A closed-loop flight's score and the plant it identified (``run --json-summary``'s ``identified``)."""
    profile = Profile()
    clock = FakeClock()
    summary = run_daemon(profile, NoHandFeed(), SimBackend(sim, clock, seed=1), clock, saved_plan=plan)
    assert summary.exit_code == 0 and summary.score is not None and summary.identified is not None
    return summary.score, summary.identified


@cache
def shape_plan(name: str) -> FlightPlan:
    return make_plan(shape(name), Profile())


NO_DRIFT = SimProfile(drift_mps=0.0)  # gain 0.78, lag, noise, dm/s telemetry; no unobservable drift


def test_that_closed_loop_tracks_the_demo_figure8_within_3_cm_with_the_default_simulator() -> None:
    closed, identified = fly_identified(shape_plan("figure8"), NO_DRIFT)  # the default delay and lag
    assert closed.tracking_rmse_m <= 0.03
    assert abs(identified["delay_s"] - 0.1) <= 0.05
    assert closed.limit_violations == 0 and closed.geofence_breaches == 0


def test_that_under_drift_the_closed_loop_keeps_its_estimate_on_the_plan() -> None:
    """The drift the telemetry cannot see is all that separates truth from plan (docs/planning.md)."""
    plan = shape_plan("star")  # a 19 s plan: 2-3.4 cm rmse, seed to seed
    path, closed = fly(plan, "closed-loop")
    missed = np.sqrt(np.mean(np.sum((path.estimate_m - path.flown_m) ** 2, axis=1)))
    aim = tracked_plans(plan, Profile()).hopped_aim  # what it aims at: the plan and the drift's wobble, after the hop
    aimed_m = np.column_stack([np.interp(path.t_s, aim.t_s, aim.position_m[:, axis]) for axis in range(3)])
    held = np.sqrt(np.mean(np.sum((path.estimate_m - aimed_m) ** 2, axis=1)))
    assert closed.estimate_tracking_rmse_m <= 0.015  # the tracker holds its estimate on the plan (wobble and all),
    assert missed > 2.0 * held  # on what it aims at closer still, and what is left is the estimate's unseen drift
    assert closed.estimate_error_final_m > 0.01
    assert closed.limit_violations == 0 and closed.geofence_breaches == 0


@pytest.mark.parametrize("name", ["figure8", "star"])
def test_that_closed_loop_beats_open_loop_fourfold_on_the_same_plan(name: str) -> None:
    plan = shape_plan(name)
    _, closed = fly(plan, "closed-loop", sim=NO_DRIFT)
    _, open_loop = fly(plan, "open-loop", sim=NO_DRIFT)
    assert closed.tracking_rmse_m <= 0.03
    assert closed.tracking_rmse_m <= 0.25 * open_loop.tracking_rmse_m


def test_that_open_loop_shrinks_the_path_by_the_velocity_gain() -> None:
    plan = shape_plan("line")
    path, _ = fly(plan, "open-loop", sim=SimProfile(drift_mps=0.0))
    planned_extent = np.ptp(plan.position_m, axis=0)
    flown_extent = np.ptp(path.flown_m, axis=0)
    assert flown_extent[0] / planned_extent[0] == pytest.approx(0.78, abs=0.04)


def test_that_closed_loop_learns_a_gain_it_was_not_told() -> None:
    plan = shape_plan("figure8")
    _, score = fly(plan, "closed-loop", sim=SimProfile(velocity_gain=0.85, drift_mps=0.0))
    assert score.tracking_rmse_m <= 0.03


def test_that_the_tracker_first_hops_to_identify_the_drone_and_then_flies_the_plan() -> None:
    plan = shape_plan("figure8")
    tracker = make_tracker(plan, Profile())
    tracker.start(0.0)
    hop = [tracker.reference_m(0.05 * k) for k in range(40)]
    assert max(float(np.linalg.norm(p - plan.position_m[0])) for p in hop) > 0.1  # out on every axis ...
    assert tracker.finished(100.0) and not tracker.finished(plan.duration_s + Profile().control.settle_s)


def test_that_a_slow_drone_with_a_delay_is_identified_and_tracked() -> None:
    sim = SimProfile(velocity_gain=0.55, velocity_time_constant_s=0.45, command_delay_s=0.15, drift_mps=0.0)
    score, identified = fly_identified(shape_plan("star"), sim)
    assert score.tracking_rmse_m <= 0.03 and score.limit_violations == 0
    assert identified["velocity_gain"] == pytest.approx(0.55, rel=0.2)
    assert identified["time_constant_s"] == pytest.approx(0.45, rel=0.2)
    assert identified["delay_s"] == pytest.approx(0.15, abs=0.05)


@pytest.mark.parametrize(("deadband_mps", "time_constant_within"), [(0.02, 0.1), (0.06, 0.25)])
def test_that_an_rc_deadband_is_identified_and_flown_through(deadband_mps: float, time_constant_within: float) -> None:
    # read as a lower gain and a longer lag, uncompensated, the fastest drone flew 3.4 cm (0.02) and 6.7 cm (0.06).
    # At 0.06 m/s the hover's wobble (its command 6.7 cm/s at 1 Hz on this drone) is mostly inside the deadband and
    # lengthens the lag read: 0.121 s here; the family at 0.06 read it within 21.3 % (41.7 % with the 1.5 Hz wobble before it kept the jerk limit)
    sim = SimProfile(velocity_gain=1.0, velocity_time_constant_s=0.1, command_delay_s=0.0, drift_mps=0.0,
                     deadband_mps=deadband_mps)  # fmt: skip
    score, identified = fly_identified(shape_plan("star"), sim)
    assert score.tracking_rmse_m <= 0.03 and score.limit_violations == 0 and score.geofence_breaches == 0
    assert identified["deadband_mps"] == pytest.approx(deadband_mps, abs=0.008)
    assert identified["velocity_gain"] == pytest.approx(1.0, rel=0.05)
    assert identified["time_constant_s"] == pytest.approx(0.1, rel=time_constant_within)


def test_that_a_drone_without_a_deadband_is_flown_without_one() -> None:
    sim = SimProfile(velocity_gain=1.0, velocity_time_constant_s=0.1, command_delay_s=0.0, drift_mps=0.0)
    _, identified = fly_identified(shape_plan("star"), sim)
    assert identified["deadband_mps"] == 0.0


def test_that_the_deadband_s_compensation_adds_to_a_moving_command_and_leaves_a_hover_at_rest() -> None:
    model = PlantModel(1.0, 0.1, 0.0, deadband_mps=0.04)
    assert model.compensated((0.1, -0.02, 0.0)) == pytest.approx((0.14, -0.06, 0.0))
    assert PlantModel(1.0, 0.1, 0.0).compensated((0.1, -0.02, 0.0)) == (0.1, -0.02, 0.0)


def test_that_commands_are_whole_cm_per_s_within_the_rc_range() -> None:
    path, _ = fly(shape_plan("star"), "closed-loop")
    cm_s = path.command_mps * 100.0
    assert np.allclose(cm_s, np.round(cm_s), atol=1e-9)
    assert np.abs(cm_s).max() <= 100


def test_that_saturation_keeps_the_flown_speed_within_the_limit() -> None:
    """A plan faster than the limits (made by hand, the planner never makes one) must not make the drone fly faster."""
    profile = Profile()
    plan = shape_plan("line")
    count = len(plan.position_m[::2])  # the same path at twice the speed: past the velocity limit
    fast = FlightPlan(
        dt_s=plan.dt_s,
        t_s=plan.t_s[:count],
        position_m=plan.position_m[::2],
        velocity_mps=plan.velocity_mps[::2] * 2.0,
        acceleration_mps2=plan.acceleration_mps2[::2] * 4.0,
    )
    path, score = fly(fast, "closed-loop", sim=SimProfile(drift_mps=0.0, velocity_noise_mps=0.0))
    assert np.abs(path.flown_velocity_mps).max(axis=0).max() <= max(profile.limits.max_velocity_mps) * 1.05
    assert score.limit_violations == 0
    assert score.final_error_m < 0.03  # and it still arrives once the plan ends


def test_that_the_tracker_holds_the_end_and_reports_finished_after_settling() -> None:
    plan = shape_plan("line")
    base = Profile()
    tracker = make_tracker(plan, base.model_copy(update={"control": ControlProfile(identification_hop_m=0.0)}))
    tracker.start(10.0)
    assert not tracker.finished(10.0 + plan.duration_s)
    assert tracker.finished(10.0 + plan.duration_s + Profile().control.settle_s)
    later_s = 10.0 + plan.duration_s + 5.0
    estimator = flight_estimator(Profile(), np.array([0.0, 0.0, 0.8]), later_s - 0.1)
    estimator.observe(later_s, Telemetry(t_s=later_s, phase=FlightPhase.FLYING, height_m=0.8))
    setpoint = tracker.step(later_s, estimator)
    assert isinstance(tracker, ClosedLoopTracker)
    assert np.all(np.abs(setpoint.as_array()) <= Profile().control.max_correction_mps + 1e-9)


def test_that_an_unknown_controller_or_an_unstarted_tracker_is_a_usage_error() -> None:
    with pytest.raises(UsageError, match="unknown controller"):
        make_tracker(shape_plan("line"), Profile(), "pid")
    with pytest.raises(UsageError, match="before start"):
        make_tracker(shape_plan("line"), Profile()).step(0.0, flight_estimator(Profile(), np.zeros(3), 0.0))


@pytest.mark.parametrize("name", SEED_THESIS_FILES)
def test_that_the_seeds_own_trajectories_fly_within_3_cm_closed_loop(name: str) -> None:
    plan = make_plan(load_seed_trajectory(seed_file(name)), Profile())
    path, closed = fly(plan, "closed-loop")
    _, steady = fly(plan, "closed-loop", sim=NO_DRIFT)
    _, open_loop = fly(plan, "open-loop", sim=NO_DRIFT)
    assert steady.tracking_rmse_m <= 0.03
    # The default drift barely shows in the dm/s reports: it adds up to about a cm over these flights
    # (2.5-3.7 cm measured; docs/planning.md: 2 of 100 default-drift flights just over 4 cm, at 4.06-4.07 cm).
    assert closed.tracking_rmse_m <= 0.04
    assert steady.tracking_rmse_m <= 0.25 * open_loop.tracking_rmse_m
    assert closed.limit_violations == 0 and closed.geofence_breaches == 0
    assert path.flown_m[:, 2].min() > Profile().flight_volume.min_altitude_m


@pytest.mark.parametrize("name", ["spiral", "zigzag", "line"])
def test_that_the_geofence_lookahead_never_trips_on_a_planned_flight(name: str) -> None:
    """The paths that come closest to the walls: where the drone heads in 0.25 s stays well inside."""
    from controller.flight.safety import SafetySupervisor

    profile = Profile()
    supervisor = SafetySupervisor(profile.safety, profile.flight_volume)
    path, _ = fly(shape_plan(name), "closed-loop")
    ahead_m = path.estimate_m + path.flown_velocity_mps * profile.safety.geofence_lookahead_s
    assert max(supervisor.geofence_breach_m(p) for p in ahead_m) == 0.0
    shrunk = profile.flight_volume.model_copy(update={"right_m": (-0.95, 0.95), "forward_m": (-0.95, 0.95)})
    tighter = SafetySupervisor(profile.safety, shrunk)  # and not by a hair: 5 cm less room still holds
    assert max(tighter.geofence_breach_m(p) for p in ahead_m) == 0.0


@pytest.mark.parametrize("rounding", ["nearest", "toward_zero"])
def test_that_a_drone_weak_from_takeoff_is_landed_with_its_identified_gain_and_the_key(
    rounding: SpeedReportRounding,
) -> None:
    """Gain 0.3 (a heavy payload, a failing motor): before, the identifier's bounds took it and the plan was flown
    to its end; now the drone model it identifies stays under ``safety.min_velocity_gain`` for the hold and the
    flight lands (exit 3) early in the plan (3.4 s in, the hop 2.6 s), the identified gain and the key in the
    reason."""
    sim = SimProfile(velocity_gain=0.3, drift_mps=0.0, speed_report_rounding=rounding)
    profile, clock, plan = Profile(), FakeClock(), shape_plan("star")
    summary = run_daemon(profile, NoHandFeed(), SimBackend(sim, clock, seed=1), clock, saved_plan=plan)
    assert summary.exit_code == EXIT_FAILSAFE and summary.landed, summary.exit_reason
    assert "responds weakly" in summary.failsafe_reason and "safety.min_velocity_gain" in summary.failsafe_reason
    assert "velocity gain 0.3" in summary.failsafe_reason
    assert summary.score is not None and summary.score.duration_s < plan.duration_s / 3


def test_that_a_drone_whose_commands_arrive_2_s_late_is_landed_for_the_delay_not_for_a_payload() -> None:
    """A command delay of 2 s (far past the identifier's 0.7 s bound) leaves a fit of gain 0.3 that explains a third
    of the reports (weak drones': 0.53-0.95): before, the landing blamed a heavy payload or a failing motor; the
    reason now names what the fit found, a response no delay up to the bound explains, and what to check."""
    sim = SimProfile(command_delay_s=2.0, drift_mps=0.0)
    profile, clock, plan = Profile(), FakeClock(), shape_plan("star")
    summary = run_daemon(profile, NoHandFeed(), SimBackend(sim, clock, seed=1), clock, saved_plan=plan)
    reason = summary.failsafe_reason
    assert summary.exit_code == EXIT_FAILSAFE and summary.landed, summary.exit_reason
    assert "payload" not in reason and "responds weakly" not in reason, reason
    assert "delay" in reason and "0.7 s" in reason and "Wi-Fi" in reason, reason
    assert "safety.min_velocity_gain" in reason, reason  # the guard that tripped is still named


def test_that_the_slowest_weak_drone_at_every_bound_is_still_said_to_respond_weakly() -> None:
    """Gain 0.3, lag 0.7 s, delay 0.5 s: its fit explains the least of any weak drone measured (0.53), its reports
    small beside their rounding; it is landed "responds weakly", never told its commands come late."""
    sim = SimProfile(velocity_gain=0.3, velocity_time_constant_s=0.7, command_delay_s=0.5, drift_mps=0.0)
    profile, clock, plan = Profile(), FakeClock(), shape_plan("figure8")
    summary = run_daemon(profile, NoHandFeed(), SimBackend(sim, clock, seed=0), clock, saved_plan=plan)
    assert summary.exit_code == EXIT_FAILSAFE and "responds weakly" in summary.failsafe_reason, summary.failsafe_reason


def test_that_the_weakest_drone_the_tracker_is_measured_on_is_not_landed_for_its_gain() -> None:
    """Gain 0.55, lag 0.45 s, delay 0.15 s: its first fits read it 0.43-0.47 for 1.5 s (the family's lowest),
    over the minimum and under the hold: it flies the plan to the end (the slow-drone test above, too)."""
    sim = SimProfile(velocity_gain=0.55, velocity_time_constant_s=0.45, command_delay_s=0.15, drift_mps=0.0)
    score, identified = fly_identified(shape_plan("figure8"), sim)
    assert identified["velocity_gain"] == pytest.approx(0.55, rel=0.05) and score.limit_violations == 0


def test_that_the_plan_clock_never_extrapolates_beyond_two_samples() -> None:
    """A plan whose t_s does not start at 0 (verify_plan refuses it; the clock must not make it worse): each
    reference lies between the samples it mixes, never outside the plan's own positions."""
    from controller.planning.tracker import _PlanClock

    plan = make_plan(shape("circle"), Profile())
    late = FlightPlan(plan.dt_s, plan.t_s + 3.0, plan.position_m, plan.velocity_mps, plan.acceleration_mps2)
    clock = _PlanClock(late, settle_s=1.0)
    clock.start_s = 0.0
    low, high = plan.position_m.min(axis=0) - 1e-9, plan.position_m.max(axis=0) + 1e-9
    for tau_s in np.arange(0.0, 6.0, 0.05):
        reference = np.array(clock.position(float(tau_s)))
        assert np.all(reference >= low) and np.all(reference <= high), (tau_s, reference)
