"""The simulator backend: a TelloPhysics drone behind the Backend interface, on the injected clock.

It talks to the physics exactly as the Tello backend talks to a drone: SI setpoints become integer
cm/s rc values (rounded, clamped to -100..100), and telemetry is decoded from the Tello state fields
(dm/s velocities, cm heights) at the drone's telemetry rate. The physics advances lazily to
``clock.now_s()`` on every call, so a FakeClock runs a flight faster than real time.
"""

from __future__ import annotations

import math

import numpy as np

from controller.backends.base import Backend
from controller.backends.errors import BackendError, BackendResult
from controller.backends.tello_units import rc_from_setpoint, setpoint_from_rc, telemetry_from_state
from controller.clock import Clock
from controller.messages import FlightPhase, FloatArray, Telemetry, Vector3, VelocitySetpoint
from controller.profile import SimProfile
from controller.sim.tello_physics import TelloPhysics


class SimBackend(Backend):
    """A simulated Tello; ``truth`` (``truth_position_m`` / ``truth_velocity_mps``) is for evaluation only."""

    def __init__(self, sim: SimProfile, clock: Clock, uri: str = "sim", seed: int | None = None) -> None:
        self.uri = uri
        self.sim = sim
        self.clock = clock
        self.physics = TelloPhysics(sim, seed=seed)
        self._connected = False
        self._period_s = 1.0 / sim.telemetry_rate_hz
        self._start_s = clock.now_s()
        self._last_sample_index = -1
        self._telemetry: Telemetry | None = None
        self.last_rc: tuple[int, int, int, int] = (0, 0, 0, 0)
        self._flew = False
        self._land_commanded = False  # our land reached a flying drone (since the last takeoff)
        self._takeoff_refusal: BackendError | None = None

    def _now(self) -> float:
        """Clock time since the backend was made (the physics' own time line), physics advanced to it.

        On the way, the state is sampled at the latest telemetry instant passed (k / telemetry_rate_hz),
        so telemetry does not depend on how often the backend is called. (``floor(x) > last`` is written
        ``x >= last + 1``, the same test for a whole ``last``: the floor is taken only when a sample is due.)
        """
        t_s = self.clock.now_s() - self._start_s
        periods = t_s / self._period_s + 1e-9
        if self._connected and periods >= self._last_sample_index + 1:
            index = math.floor(periods)
            sample_s = index * self._period_s
            fields = self.physics.state_fields(sample_s)
            self._telemetry = telemetry_from_state(self._start_s + sample_s, self.physics.phase, fields)
            self._last_sample_index = index
        self.physics.advance(t_s)
        return t_s

    def connect(self) -> None:
        t_s = self._now()
        self.physics.note_command(t_s)
        self._last_sample_index = math.floor(t_s / self._period_s + 1e-9) - 1  # first sample: now
        self._connected = True

    def _require_connected(self, origin: str) -> float:
        if not self._connected:
            raise BackendError(BackendResult.CONNECTION_FAILED, origin, "not connected", "call connect() first")
        return self._now()

    def takeoff(self) -> None:
        refusal = self.physics.takeoff(self._require_connected("takeoff()"))
        self._takeoff_refusal = None
        if refusal is None:
            self._flew, self._land_commanded = True, False
        if refusal is not None:
            result = BackendResult.LOW_BATTERY if "motor stop" in refusal else BackendResult.COMMAND_REFUSED
            self._takeoff_refusal = BackendError(
                result, "takeoff()", refusal, "charge the battery" if "motor" in refusal else None
            )
            raise self._takeoff_refusal

    def takeoff_refusal(self) -> BackendError | None:
        return self._takeoff_refusal

    def land(self) -> None:
        t_s = self._require_connected("land()")
        if self.physics.phase in (FlightPhase.TAKING_OFF, FlightPhase.FLYING):
            self._land_commanded = True
        self.physics.land(t_s)

    def emergency(self) -> None:
        self.physics.emergency(self._require_connected("emergency()"))

    def send_velocity(self, setpoint: VelocitySetpoint) -> VelocitySetpoint:
        self.last_rc = rc_from_setpoint(setpoint)
        self.physics.rc(self._require_connected("send_velocity()"), *self.last_rc)
        return setpoint_from_rc(self.last_rc)

    def telemetry(self) -> Telemetry | None:
        """The latest 10 Hz state sample (decoded as the Tello backend decodes it), None before connect."""
        if not self._connected:
            return None
        self._now()
        return self._telemetry

    def close(self) -> None:
        if self._connected and self.physics.phase in (FlightPhase.TAKING_OFF, FlightPhase.FLYING):
            self.land()
        self._connected = False

    @property
    def landed_by(self) -> str | None:
        """The simulator knows: our land, its own auto-land, the motors cut, or still in the air (unknown)."""
        if not self._flew:
            return None
        phase = self.physics.phase
        if phase is FlightPhase.EMERGENCY:
            return "emergency"
        if phase is not FlightPhase.LANDED:
            return "unknown"
        return "command" if self._land_commanded else "drone_auto_land"

    @property
    def phase(self) -> FlightPhase:
        return self.physics.phase if self._connected else FlightPhase.DISCONNECTED

    def truth(self) -> tuple[Vector3, Vector3]:
        """The true position and velocity now, both at one instant, as plain floats (the daemon keeps them with
        each tick)."""
        self._now()
        return self.physics.truth()

    @property
    def truth_position_m(self) -> FloatArray:
        return np.array(self.truth()[0])

    @property
    def truth_velocity_mps(self) -> FloatArray:
        return np.array(self.truth()[1])
