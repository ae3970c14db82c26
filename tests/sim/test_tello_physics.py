"""The simulated Tello behaves like the drone: lag, gain, device units, auto-land, battery, seeds."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from controller.choices import SpeedReportRounding
from controller.messages import FlightPhase
from controller.profile import SimProfile
from controller.sim.tello_physics import TelloPhysics, format_state

TELLO_FIELDS = [
    "mid", "x", "y", "z", "mpry", "pitch", "roll", "yaw", "vgx", "vgy", "vgz",
    "templ", "temph", "tof", "h", "bat", "baro", "time", "agx", "agy", "agz",
]  # fmt: skip


def flying(sim: SimProfile | None = None, seed: int = 1) -> TelloPhysics:
    drone = TelloPhysics(sim or SimProfile(), seed=seed)
    assert drone.takeoff(0.0) is None
    drone.advance(drone.sim.takeoff_duration_s + 0.01)
    assert drone.phase is FlightPhase.FLYING
    return drone


def hold_rc(
    drone: TelloPhysics, start_s: float, end_s: float, rc: tuple[int, int, int, int], period_s: float = 0.05
) -> None:
    t = start_s
    while t < end_s - 1e-9:
        drone.rc(t, *rc)
        t += period_s
    drone.advance(end_s)


def test_that_a_steady_rc_flies_at_the_gain_times_the_command() -> None:
    quiet = SimProfile(drift_mps=0.0, velocity_noise_mps=0.0)
    drone = flying(quiet)
    t0 = drone.t_s
    hold_rc(drone, t0, t0 + 3.0, (0, 50, 0, 0))
    assert drone.velocity_mps[1] == pytest.approx(0.78 * 0.5, abs=1e-3)
    assert abs(drone.velocity_mps[0]) < 1e-9


def test_that_a_deadband_takes_its_cm_s_off_each_channel_and_all_of_a_smaller_rc() -> None:
    # the seed's figure read as a unit gain: 15 cm/s commanded, 11.7 flown, behind 3.3 cm/s
    quiet = SimProfile(drift_mps=0.0, velocity_noise_mps=0.0, velocity_gain=1.0, deadband_mps=0.033)
    drone = flying(quiet)
    t0 = drone.t_s
    hold_rc(drone, t0, t0 + 3.0, (-15, 15, 3, 0))
    right, forward, up = drone.velocity_mps
    assert forward == pytest.approx(0.117, abs=1e-3) and right == pytest.approx(-0.117, abs=1e-3)
    assert abs(up) < 1e-9  # 3 cm/s is inside the deadband: nothing flies
    assert SimProfile().deadband_mps == 0.0  # the default figures are the deadband-free ones


def test_that_the_velocity_follows_a_first_order_lag() -> None:
    quiet = SimProfile(drift_mps=0.0, velocity_gain=1.0, velocity_time_constant_s=0.4, command_delay_s=0.0)
    drone = flying(quiet)
    t0 = drone.t_s
    hold_rc(drone, t0, t0 + 0.4, (40, 0, 0, 0), period_s=0.01)
    assert drone.velocity_mps[0] == pytest.approx(0.4 * (1 - math.exp(-1)), rel=1e-3)


@pytest.mark.parametrize("delay_s", [0.05, 0.15, 0.3])
def test_that_an_rc_takes_effect_after_the_command_delay_and_then_follows_the_lag(delay_s: float) -> None:
    quiet = SimProfile(drift_mps=0.0, velocity_gain=1.0, velocity_time_constant_s=0.25, command_delay_s=delay_s)
    drone = flying(quiet)
    t0 = drone.t_s
    drone.rc(t0, 50, 0, 0, 0)  # one rc, held
    drone.advance(t0 + delay_s - 0.01)
    assert drone.velocity_mps[0] == 0.0  # nothing yet: the rc is still on its way
    drone.advance(t0 + delay_s + 0.25)
    assert drone.velocity_mps[0] == pytest.approx(0.5 * (1 - math.exp(-1)), rel=1e-3)


def test_that_delayed_rc_values_arrive_in_order_and_each_holds_until_the_next() -> None:
    quiet = SimProfile(drift_mps=0.0, velocity_gain=1.0, velocity_time_constant_s=0.01, command_delay_s=0.2)
    drone = flying(quiet)
    t0 = drone.t_s
    drone.rc(t0, 30, 0, 0, 0)
    drone.rc(t0 + 0.1, -20, 0, 0, 0)
    drone.advance(t0 + 0.29)  # only the first has arrived (at +0.2)
    assert drone.velocity_mps[0] == pytest.approx(0.3, abs=1e-3)
    drone.advance(t0 + 0.5)  # the second arrived at +0.3
    assert drone.velocity_mps[0] == pytest.approx(-0.2, abs=1e-3)


def test_that_an_rc_still_on_its_way_when_landing_starts_is_not_flown() -> None:
    drone = flying(SimProfile(drift_mps=0.0, command_delay_s=0.3))
    t0 = drone.t_s
    drone.rc(t0, 0, 80, 0, 0)
    assert drone.land(t0 + 0.1) is None
    drone.advance(t0 + 1.0)
    assert abs(drone.velocity_mps[1]) < 1e-9


def test_that_the_state_has_exactly_the_tello_fields_in_device_units() -> None:
    drone = flying(SimProfile(drift_mps=0.0, velocity_noise_mps=0.0, height_noise_m=0.0))
    t0 = drone.t_s
    hold_rc(drone, t0, t0 + 3.0, (0, 40, 30, 0))  # forward and up
    fields = drone.state_fields(drone.t_s)
    assert list(fields) == TELLO_FIELDS
    assert fields["vgx"] == round(10 * 0.78 * 0.4)  # forward, dm/s
    assert fields["vgy"] == 0  # right
    assert fields["vgz"] == -round(10 * 0.78 * 0.3)  # vgz points down
    assert fields["h"] == round(100 * drone.height_m)  # cm
    assert fields["agz"] == pytest.approx(-1000.0, abs=5.0)  # specific force at steady speed
    assert (fields["mid"], fields["x"], fields["y"], fields["z"]) == (-2, -200, -200, -200)
    assert all(isinstance(fields[k], int) for k in TELLO_FIELDS if k not in ("mpry", "baro", "agx", "agy", "agz"))


@pytest.mark.parametrize(
    ("rounding", "reported"),
    [("nearest", (4, -2, -3)), ("toward_zero", (3, -1, -2))],  # (vgx, vgy, vgz): 0.37 forward, 0.17 left, 0.27 up
)
def test_that_the_speeds_reach_whole_dm_s_by_the_profiles_rounding(
    rounding: SpeedReportRounding, reported: tuple[int, ...]
) -> None:
    sim = SimProfile(drift_mps=0.0, velocity_noise_mps=0.0, velocity_gain=1.0, speed_report_rounding=rounding)
    drone = flying(sim)
    t0 = drone.t_s
    hold_rc(drone, t0, t0 + 3.0, (-17, 37, 27, 0))
    fields = drone.state_fields(drone.t_s)
    assert (fields["vgx"], fields["vgy"], fields["vgz"]) == reported
    assert all(isinstance(fields[k], int) for k in ("vgx", "vgy", "vgz"))


def test_that_the_state_string_has_the_tello_layout() -> None:
    drone = flying()
    text = format_state(drone.state_fields(drone.t_s))
    pattern = (
        r"mid:-?\d+;x:-?\d+;y:-?\d+;z:-?\d+;mpry:-?\d+,-?\d+,-?\d+;pitch:-?\d+;roll:-?\d+;yaw:-?\d+;"
        r"vgx:-?\d+;vgy:-?\d+;vgz:-?\d+;templ:\d+;temph:\d+;tof:\d+;h:\d+;bat:\d+;baro:-?\d+\.\d\d;time:\d+;"
        r"agx:-?\d+\.\d\d;agy:-?\d+\.\d\d;agz:-?\d+\.\d\d;\r\n"
    )
    assert re.fullmatch(pattern, text), text


def test_that_the_drone_lands_itself_after_15_s_without_any_command() -> None:
    drone = flying()
    last_s = drone.last_command_s
    drone.advance(last_s + 14.9)
    assert drone.phase is FlightPhase.FLYING
    drone.advance(last_s + 15.05)
    assert drone.phase is FlightPhase.LANDING  # type: ignore[comparison-overlap]  # moved by the call before; mypy keeps the narrowing
    assert any("auto-land" in what for _, what in drone.events)


def test_that_an_rc_command_resets_the_auto_land_timer() -> None:
    drone = flying()
    for _ in range(4):
        drone.rc(drone.last_command_s + 10.0, 0, 0, 0, 0)
    drone.advance(drone.last_command_s + 10.0)
    assert drone.phase is FlightPhase.FLYING


def test_that_takeoff_is_refused_on_a_low_battery() -> None:
    drone = TelloPhysics(SimProfile(battery_pct=8.0))
    assert drone.takeoff(0.0) == "error motor stop"
    assert drone.phase is FlightPhase.LANDED


def test_that_a_battery_a_rounding_error_above_the_auto_land_level_still_lands_and_time_moves_on() -> None:
    # Once the physics hung here: the auto-land event fell a few ulp ahead, on the current time, and
    # advance() stepped by zero for ever (seen after ~10 minutes of hovering from a full battery).
    sim = SimProfile(
        takeoff_min_battery_pct=5.0,
        auto_land_battery_pct=5.0,
        battery_pct=5.0 + 5e-15,
        battery_idle_drain_pct_per_min=0.0,
        battery_drain_pct_per_min=10.0,
    )
    drone = TelloPhysics(sim, seed=3)
    drone.advance(1000.0)  # late in a session, where a few ulp of battery are less than one ulp of time
    assert drone.takeoff(1000.0) is None
    drone.advance(1001.0)
    assert drone.t_s == 1001.0
    assert drone.phase in (FlightPhase.LANDING, FlightPhase.LANDED)
    assert any("battery" in what for _, what in drone.events)


def test_that_the_battery_drains_faster_in_flight_and_a_low_battery_lands() -> None:
    sim = SimProfile(battery_pct=12.0, battery_drain_pct_per_min=6.0, auto_land_battery_pct=5.0)
    idle = TelloPhysics(sim)
    idle.advance(60.0)
    drone = flying(sim)
    start_pct = drone.battery_pct
    t0 = drone.t_s
    hold_rc(drone, t0, t0 + 60.0, (0, 0, 0, 0), period_s=1.0)
    assert 12.0 - idle.battery_pct == pytest.approx(sim.battery_idle_drain_pct_per_min, rel=1e-6)
    assert start_pct - drone.battery_pct == pytest.approx(6.0, rel=1e-3)
    hold_rc(drone, drone.t_s, drone.t_s + 30.0, (0, 0, 0, 0), period_s=1.0)
    assert drone.phase in (FlightPhase.LANDING, FlightPhase.LANDED)
    assert any("battery" in what for _, what in drone.events)


def test_that_takeoff_and_landing_take_their_configured_times() -> None:
    sim = SimProfile(takeoff_duration_s=2.0, land_duration_s=1.5, takeoff_height_m=0.7)
    drone = TelloPhysics(sim)
    drone.takeoff(0.0)
    drone.advance(1.0)
    assert drone.phase is FlightPhase.TAKING_OFF and 0.0 < drone.height_m < 0.7
    drone.advance(2.01)
    assert drone.phase is FlightPhase.FLYING and drone.height_m == pytest.approx(0.7)  # type: ignore[comparison-overlap]  # moved by the call before; mypy keeps the narrowing
    drone.land(3.0)
    drone.advance(4.4)
    assert drone.phase is FlightPhase.LANDING
    drone.advance(4.51)
    assert drone.phase is FlightPhase.LANDED and drone.height_m == 0.0


def test_that_emergency_drops_the_drone_and_ignores_rc() -> None:
    drone = flying()
    drone.emergency(drone.t_s)
    drone.rc(drone.t_s + 0.1, 0, 50, 0, 0)
    drone.advance(drone.t_s + 1.0)
    assert drone.phase is FlightPhase.EMERGENCY
    assert drone.height_m == 0.0 and np.allclose(drone.velocity_mps, 0.0)


def test_that_a_seed_repeats_drift_and_noise_exactly_and_another_seed_differs() -> None:
    def run(seed: int) -> tuple[np.ndarray, list[int]]:
        drone = flying(seed=seed)
        readings = []
        for _ in range(100):
            drone.rc(drone.t_s, 20, 0, 0, 0)
            readings.append(int(drone.state_fields(drone.t_s + 0.1)["vgy"]))
        return drone.position_m, readings

    first, again, other = run(3), run(3), run(4)
    assert np.array_equal(first[0], again[0]) and first[1] == again[1]
    assert not np.array_equal(first[0], other[0])


def test_that_a_steady_drift_bias_adds_a_constant_velocity_and_leaves_the_wander_as_it_was() -> None:
    def drifts(seed: int, bias_mps: float) -> np.ndarray:
        drone = flying(SimProfile(drift_bias_mps=bias_mps), seed=seed)
        samples = []
        for k in range(1, 60):
            drone.advance(drone.sim.takeoff_duration_s + 0.2 * k)
            samples.append(drone.velocity_mps.copy())  # hovering: the ground velocity is the drift
        return np.array(samples)

    wander, biased, elsewhere = drifts(3, 0.0), drifts(3, 0.004), drifts(4, 0.004) - drifts(4, 0.0)
    difference = biased - wander
    assert np.ptp(wander[:, :2], axis=0).max() > 1e-4  # the wander moves; the bias does not move it
    assert np.allclose(difference, difference[0], atol=1e-15)
    assert math.isclose(float(np.hypot(*difference[0, :2])), 0.004, rel_tol=1e-9) and difference[0, 2] == 0.0
    assert not np.allclose(elsewhere[0], difference[0], atol=1e-4)  # each flight draws its own direction


def test_that_the_drift_integral_is_the_drift_s_share_of_the_position_and_starts_again_at_each_takeoff() -> None:
    drone = flying(SimProfile(drift_mps=0.004, velocity_noise_mps=0.0, command_delay_s=0.0), seed=2)
    start_m = drone.position_m[:2].copy()  # what the drift carried it during the takeoff: the integral's start
    taken_off_m = np.array(drone.drift_integral_m)
    hold_rc(drone, drone.t_s, drone.t_s + 6.0, (20, -10, 0, 0))
    hold_rc(drone, drone.t_s, drone.t_s + 4.0, (0, 0, 0, 0))  # the lag settles: the commands' share is known
    commanded_m = drone.sim.velocity_gain * np.array([0.2, -0.1]) * 6.0
    carried_m = drone.position_m[:2] - start_m - commanded_m
    assert np.abs(taken_off_m).max() > 1e-5 and np.abs(carried_m).max() > 1e-3  # it drifted, in the air as well
    assert np.allclose(np.array(drone.drift_integral_m) - taken_off_m, carried_m, atol=1e-9)
    assert drone.land(drone.t_s) is None
    drone.advance(drone.t_s + drone.sim.land_duration_s + 0.5)
    assert drone.takeoff(drone.t_s) is None
    assert drone.drift_integral_m == (0.0, 0.0)  # a new flight: nothing carried yet


def test_that_the_flown_path_does_not_depend_on_how_often_it_is_advanced() -> None:
    coarse, fine = flying(seed=5), flying(seed=5)
    t0 = coarse.t_s
    for k in range(40):
        t = t0 + 0.05 * k
        coarse.rc(t, 30, -20, 10, 0)
        fine.rc(t, 30, -20, 10, 0)
        for j in range(1, 5):
            fine.advance(t + 0.01 * j)
    coarse.advance(t0 + 2.0)
    fine.advance(t0 + 2.0)
    assert np.allclose(coarse.position_m, fine.position_m, atol=1e-12)


def test_that_yaw_turns_the_body_frame() -> None:
    drone = flying(SimProfile(drift_mps=0.0, velocity_noise_mps=0.0, command_delay_s=0.0))
    t0 = drone.t_s
    hold_rc(drone, t0, t0 + 1.5, (0, 0, 0, 60))  # 90 degrees clockwise
    assert drone.yaw_deg == pytest.approx(90.0, abs=1e-6)
    start = drone.position_m
    hold_rc(drone, drone.t_s, drone.t_s + 3.0, (0, 50, 0, 0))  # body forward is now drone-frame right
    moved = drone.position_m - start
    assert moved[0] > 0.5 and abs(moved[1]) < 0.01


def test_that_a_flight_takes_as_many_integration_steps_after_an_hour_on_the_floor(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The drift's 0.1 s grid stays on the telemetry's instants however long the drone has been on: a grid
    summed step by step wandered off them (2 ns after an hour), and each sample then cost a step more."""
    steps = 0
    integrate = TelloPhysics._integrate

    def counted(self: TelloPhysics, dt_s: float) -> None:
        nonlocal steps
        steps += dt_s > 0.0
        integrate(self, dt_s)

    monkeypatch.setattr(TelloPhysics, "_integrate", counted)

    def steps_of_a_flight(on_floor_s: float) -> int:
        nonlocal steps
        drone = TelloPhysics(SimProfile(), seed=2)
        assert drone.takeoff(on_floor_s) is None
        first = round(on_floor_s / 0.1) + 40  # after the takeoff
        drone.advance(first * 0.1)
        assert drone.phase is FlightPhase.FLYING
        steps, jitter = 0, np.random.default_rng(0)
        for k in range(first, first + 100):
            drone.state_fields(k * 0.1)  # the backend samples at index * period
            for tick_s in (k * 0.1, k * 0.1 + 0.05):  # the real clock wakes a little after each deadline
                drone.rc(tick_s + jitter.uniform(20e-6, 300e-6), 20, -10, 0, 0)
        return steps

    assert steps_of_a_flight(3600.0) == steps_of_a_flight(0.0)
