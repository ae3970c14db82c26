"""The safety supervisor: guards with an explicit precedence, the most severe active one wins.

Like PX4's failsafe framework: inputs are flags and readings where the healthy value is the quiet one,
``update(now_s, inputs)`` takes time as an argument (tests step a fake clock), levels are ordered
warn < hover < land < emergency, and an emergency latches until the supervisor is made anew.
Operator ``stop`` and ``land`` are events of the state machine and act at once; this module holds
what the drone's state forces regardless of what the operator wants.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from controller.messages import FloatArray, Telemetry
from controller.planning.volume import box_bounds
from controller.profile import FlightVolumeProfile, SafetyProfile

BATTERY_WARN_MARGIN_PCT = 5.0


class Failsafe(IntEnum):
    """Failsafe levels in order of precedence."""

    NONE = 0
    WARN = 1
    HOVER = 2
    LAND = 3
    EMERGENCY = 4


@dataclass(frozen=True, slots=True)
class SafetyInputs:
    """What the supervisor looks at each tick."""

    airborne: bool
    telemetry: Telemetry | None
    estimate_m: FloatArray | None = None
    interrupts: int = 0  # SIGINT/SIGTERM received so far
    last_command_s: float | None = None  # when the backend last got any command


@dataclass(frozen=True, slots=True)
class SafetyVerdict:
    level: Failsafe
    reasons: tuple[str, ...] = ()

    @property
    def reason(self) -> str:
        return "; ".join(self.reasons)


class SafetySupervisor:
    """Turns the drone's state into the most severe failsafe that applies now."""

    def __init__(self, safety: SafetyProfile, volume: FlightVolumeProfile) -> None:
        self.safety = safety
        self.volume = volume
        self._emergency_reason: str | None = None
        self._airborne_since_s: float | None = None

    def takeoff_check(self, now_s: float, telemetry: Telemetry | None) -> tuple[bool, str]:
        """Whether a takeoff (or, aloft, a new plan) may start now, and why not."""
        if telemetry is None:
            return False, "no telemetry from the drone yet"
        age_s = now_s - telemetry.t_s
        if age_s > self.safety.telemetry_timeout_s:
            return False, f"telemetry is {age_s:.1f} s old"
        if telemetry.battery_pct < self.safety.battery_takeoff_min_pct:
            return False, (
                f"battery {telemetry.battery_pct:.0f}% is under the takeoff minimum "
                f"{self.safety.battery_takeoff_min_pct:.0f}%"
            )
        if self._emergency_reason is not None:
            return False, f"emergency latched: {self._emergency_reason}"
        return True, "ok"

    def update(self, now_s: float, inputs: SafetyInputs) -> SafetyVerdict:
        """The failsafe level for this tick with every reason that applies, most severe first."""
        found: list[tuple[Failsafe, str]] = []
        if inputs.interrupts >= 2 and self._emergency_reason is None:
            self._emergency_reason = "second interrupt: emergency stop"
        if self._emergency_reason is not None:
            found.append((Failsafe.EMERGENCY, self._emergency_reason))
        if inputs.interrupts == 1:
            found.append((Failsafe.LAND, "interrupted: landing before exit"))
        if inputs.airborne:
            if self._airborne_since_s is None:
                self._airborne_since_s = now_s
            found.extend(self._airborne_checks(now_s, inputs))
        else:
            self._airborne_since_s = None
        if not found:
            return SafetyVerdict(Failsafe.NONE)
        found.sort(key=lambda item: item[0], reverse=True)
        return SafetyVerdict(found[0][0], tuple(reason for _, reason in found))

    def flight_time_left_s(self, now_s: float) -> float:
        """How long the drone may still fly before the flight-time guard lands it (all of it on the ground)."""
        flown_s = 0.0 if self._airborne_since_s is None else now_s - self._airborne_since_s
        return self.safety.max_flight_time_s - flown_s

    def _airborne_checks(self, now_s: float, inputs: SafetyInputs) -> list[tuple[Failsafe, str]]:
        s = self.safety
        found: list[tuple[Failsafe, str]] = []
        telemetry = inputs.telemetry
        if telemetry is None:
            found.append((Failsafe.LAND, "no telemetry while airborne"))
        else:
            age_s = now_s - telemetry.t_s
            if age_s > s.telemetry_land_after_s:
                found.append((Failsafe.LAND, f"telemetry lost for {age_s:.1f} s"))
            elif age_s > s.telemetry_timeout_s:
                found.append((Failsafe.HOVER, f"telemetry stale for {age_s * 1e3:.0f} ms"))
            if telemetry.battery_pct < s.battery_land_pct:
                found.append((Failsafe.LAND, f"battery {telemetry.battery_pct:.0f}% under {s.battery_land_pct:.0f}%"))
            elif telemetry.battery_pct < s.battery_land_pct + BATTERY_WARN_MARGIN_PCT:
                found.append((Failsafe.WARN, f"battery low ({telemetry.battery_pct:.0f}%)"))
        if self._airborne_since_s is not None and now_s - self._airborne_since_s > s.max_flight_time_s:
            found.append((Failsafe.LAND, f"flight time over {s.max_flight_time_s:.0f} s"))
        if inputs.estimate_m is not None:
            found.extend(self._geofence_checks(now_s, inputs.estimate_m, telemetry))
        if inputs.last_command_s is not None and now_s - inputs.last_command_s > s.keepalive_period_s:
            found.append((Failsafe.WARN, f"no command for {now_s - inputs.last_command_s:.1f} s"))
        return found

    def _geofence_checks(
        self, now_s: float, estimate_m: FloatArray, telemetry: Telemetry | None
    ) -> list[tuple[Failsafe, str]]:
        """Land when the estimate is outside the volume, or will be once a stop takes effect.

        The drone answers a new command only after its response lag, so the position that counts is the
        estimate carried on at the reported velocity for ``safety.geofence_lookahead_s``. Plans keep
        ``flight_volume.margin_m`` inside the walls and brake towards their extremes, which kept that
        lookahead at least 8 cm inside the box on every planned flight measured (docs/realtime.md).
        """
        breach_m = self.geofence_breach_m(estimate_m)
        if breach_m > 0.0:
            return [(Failsafe.LAND, f"outside the flight volume by {breach_m:.2f} m")]
        fresh = telemetry is not None and now_s - telemetry.t_s <= self.safety.telemetry_timeout_s
        if not fresh or telemetry is None:
            return []
        ahead_m = estimate_m + np.asarray(telemetry.velocity_mps) * self.safety.geofence_lookahead_s
        ahead_breach_m = self.geofence_breach_m(ahead_m)
        if ahead_breach_m > 0.0:
            return [
                (
                    Failsafe.LAND,
                    f"leaving the flight volume: {100 * ahead_breach_m:.1f} cm out within "
                    f"{self.safety.geofence_lookahead_s:g} s at the current velocity",
                )
            ]
        return []

    def geofence_breach_m(self, position_m: FloatArray) -> float:
        """How far ``position_m`` lies outside the flight volume's walls and ceiling (0 inside).

        The floor is not a breach here: takeoff and landing pass through it, and plans are checked
        against the minimum altitude before any flight.
        """
        low, high = box_bounds(self.volume)
        low[2] = -np.inf
        outside = np.maximum(low - position_m, 0.0) + np.maximum(position_m - high, 0.0)
        return float(np.linalg.norm(outside))
