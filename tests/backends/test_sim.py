"""The simulator backend talks to its physics exactly as the Tello backend talks to a drone."""

from __future__ import annotations

import numpy as np
import pytest

from controller.backends.base import Backend
from controller.backends.errors import BackendError, BackendResult
from controller.backends.registry import open_backend
from controller.backends.sim import SimBackend
from controller.backends.tello_units import rc_from_setpoint
from controller.clock import FakeClock
from controller.messages import FlightPhase, VelocitySetpoint
from controller.profile import Profile, SimProfile


def airborne(sim: SimProfile | None = None) -> tuple[SimBackend, FakeClock]:
    clock = FakeClock(100.0)
    backend = SimBackend(sim or SimProfile(), clock)
    backend.connect()
    backend.takeoff()
    clock.advance(backend.sim.takeoff_duration_s + 0.2)
    return backend, clock


def test_that_setpoints_become_rounded_clamped_integer_cm_per_s() -> None:
    assert rc_from_setpoint(VelocitySetpoint(0.123, -0.456, 0.005, 12.6)) == (12, -46, 0, 13)
    assert rc_from_setpoint(VelocitySetpoint(1.7, -2.0, float("nan"), -300.0)) == (100, -100, 0, -100)
    assert all(isinstance(v, int) for v in rc_from_setpoint(VelocitySetpoint(0.5, 0.5, 0.5)))


def test_that_the_sim_backend_is_a_backend_and_starts_disconnected() -> None:
    backend = SimBackend(SimProfile(), FakeClock())
    assert isinstance(backend, Backend)
    assert backend.telemetry() is None
    assert backend.phase is FlightPhase.DISCONNECTED
    with pytest.raises(BackendError):
        backend.takeoff()


def test_that_takeoff_is_non_blocking_and_shows_in_telemetry() -> None:
    clock = FakeClock()
    backend = SimBackend(SimProfile(), clock)
    backend.connect()
    backend.takeoff()
    clock.advance(0.1)  # the next 10 Hz sample shows it
    first = backend.telemetry()
    assert first is not None and first.phase is FlightPhase.TAKING_OFF
    clock.advance(3.2)
    telemetry = backend.telemetry()
    assert telemetry is not None and telemetry.phase is FlightPhase.FLYING
    assert telemetry.height_m == pytest.approx(0.8, abs=0.03)


def test_that_telemetry_arrives_at_10_hz_on_the_injected_clock() -> None:
    backend, clock = airborne()
    stamps = set()
    for _ in range(40):  # 2 s polled at 20 Hz
        telemetry = backend.telemetry()
        assert telemetry is not None
        stamps.add(round(telemetry.t_s, 6))
        clock.advance(0.05)
    assert len(stamps) == 20
    assert np.allclose(np.diff(sorted(stamps)), 0.1)


def test_that_telemetry_reports_the_true_velocity_in_si_within_the_dm_per_s_step() -> None:
    backend, clock = airborne(SimProfile(velocity_noise_mps=0.0))
    for _ in range(60):
        backend.send_velocity(VelocitySetpoint(right_mps=0.3, forward_mps=-0.2, up_mps=0.1))
        clock.advance(0.05)
    telemetry = backend.telemetry()
    assert telemetry is not None
    assert np.allclose(telemetry.velocity_mps, backend.truth_velocity_mps, atol=0.05 + 1e-9)
    assert telemetry.velocity_mps[0] > 0 and telemetry.velocity_mps[1] < 0 and telemetry.velocity_mps[2] > 0
    assert backend.last_rc == (30, -20, 10, 0)


def test_that_a_low_battery_takeoff_raises_low_battery() -> None:
    backend = SimBackend(SimProfile(battery_pct=5.0), FakeClock())
    backend.connect()
    with pytest.raises(BackendError) as caught:
        backend.takeoff()
    assert caught.value.result is BackendResult.LOW_BATTERY


def test_that_close_lands_an_airborne_drone() -> None:
    backend, _ = airborne()
    backend.close()
    assert backend.physics.phase is FlightPhase.LANDING


def test_that_the_registry_opens_sim_and_seeded_sim() -> None:
    profile = Profile()
    plain = open_backend("sim", profile, FakeClock())
    seeded = open_backend("sim:7", profile, FakeClock())
    assert isinstance(plain, SimBackend) and isinstance(seeded, SimBackend)
    assert seeded.uri == "sim:7"


@pytest.mark.parametrize("uri", ["sim:seven", "nope", "", "ftp://drone"])
def test_that_the_registry_refuses_uris_nobody_owns(uri: str) -> None:
    with pytest.raises(BackendError) as caught:
        open_backend(uri, Profile(), FakeClock())
    assert caught.value.result is BackendResult.BAD_URI
