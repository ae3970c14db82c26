"""The one interface every drone backend implements.

A backend never blocks the control loop: ``takeoff`` and ``land`` start the manoeuvre and return;
its progress shows in ``telemetry().phase``. ``send_velocity`` is called once per control tick with SI
values and returns the command the drone really got (after the device's rounding and clamping), so
the estimator models what was flown. Device units (cm/s integers, dm/s telemetry) exist only inside a
backend (``tello_units.py`` for the Tello SDK's).

A backend is a context manager, as cflib's ``SyncCrazyflie`` is: ``with backend:`` connects, and
leaving the block, however it is left, closes the link, which lands a drone still in the air.
"""

from __future__ import annotations

from types import TracebackType
from typing import Protocol, Self, runtime_checkable

from controller.backends.errors import BackendError
from controller.messages import Telemetry, VelocitySetpoint


@runtime_checkable
class Backend(Protocol):
    """A drone the controller can fly. Implementations subclass it to inherit the context manager."""

    uri: str

    def connect(self) -> None:
        """Reach the drone (raises BackendError with a hint if it cannot)."""

    def takeoff(self) -> None:
        """Start a takeoff to the drone's hover height; returns at once."""

    def land(self) -> None:
        """Start landing; returns at once. Safe to call in any phase."""

    def emergency(self) -> None:
        """Stop the motors now (the drone falls)."""

    def send_velocity(self, setpoint: VelocitySetpoint) -> VelocitySetpoint:
        """Command a velocity in the drone frame until the next call; returns what the drone was sent
        (hover when nothing could be sent)."""
        ...

    def telemetry(self) -> Telemetry | None:
        """The latest state received, or None before the first one. Never blocks."""

    def close(self) -> None:
        """Release the link; lands first if the drone is still airborne."""

    def __enter__(self) -> Self:
        self.connect()
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.close()

    def takeoff_refusal(self) -> BackendError | None:
        """Why the drone refused the last takeoff and stayed on the ground (``result`` LOW_BATTERY: for its
        battery); None if it took off, was never asked, or keeps no such record."""
        return None

    @property
    def landed_by(self) -> str | None:
        """Who brought the drone down last, as far as the evidence goes: ``command`` (our land),
        ``drone_auto_land`` (the drone by itself), ``emergency`` (motors cut) or ``unknown`` (no
        telemetry showed the ground); None if it never flew or keeps no witness (the daemon then goes
        by the last telemetry). Valid after ``close()`` too."""
        return None

    @property
    def emergency_landed_instead(self) -> bool:
        """True when the last emergency was not taken as a motor stop and the drone was landed instead: fresh
        state still showed it up after the emergency was sent again (Tello), or nothing listens for it (ROS).
        ``landed_by`` then says how that landing ended. Valid after ``close()`` too."""
        return False
