"""The one interface every drone backend implements, and the URI that picks one.

A backend never blocks the control loop: ``takeoff`` and ``land`` start the manoeuvre and return;
its progress shows in ``telemetry().phase``. ``send_velocity`` is called once per control tick.
Device units (cm/s integers, dm/s telemetry) exist only inside a backend.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from controller.messages import Telemetry, VelocitySetpoint


@runtime_checkable
class Backend(Protocol):
    """A drone the controller can fly."""

    uri: str

    def connect(self) -> None:
        """Reach the drone (raises BackendError with a hint if it cannot)."""

    def takeoff(self) -> None:
        """Start a takeoff to the drone's hover height; returns at once."""

    def land(self) -> None:
        """Start landing; returns at once. Safe to call in any phase."""

    def emergency(self) -> None:
        """Stop the motors now (the drone falls)."""

    def send_velocity(self, setpoint: VelocitySetpoint) -> None:
        """Command a velocity in the drone frame until the next call."""

    def telemetry(self) -> Telemetry | None:
        """The latest state received, or None before the first one. Never blocks."""

    def close(self) -> None:
        """Release the link; lands first if the drone is still airborne."""
