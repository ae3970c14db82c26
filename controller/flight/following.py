"""Is the drone following what it is told? A guard of the safety supervisor: hover, then land, when not.

Three ways a drone that answers and streams state can still not follow, each seen on real setups
(docs/tello.md): it ignores ``rc`` (a Tello not in joystick mode, a frozen emulator), it drifts off the
plan (wind, a bad optical-flow floor), or its reported velocity has the opposite sign to ours (the vgx
sign question: DJITelloPy #96). The guard watches, on fresh telemetry only:

- plan error: the position estimate more than ``following_error_max_m`` from the plan's reference
  for ``following_hold_s``;
- no motion: a commanded speed of at least ``following_min_command_mps`` with a measured speed under
  ``following_min_measured_mps`` for ``following_hold_s``;
- wrong sign: over the last ``following_window_s``, on an axis that was really commanded, the
  correlation of commanded and measured velocity at or under ``following_anticorrelation``;
- off its response: while a plan is flown (the identification hop included, whose out-and-back
  commands hide a drone flying off from the three checks above for seconds), the reported velocity
  more than ``following_velocity_error_mps`` beyond its rounding cell from the velocity the commands
  sent should produce (the identified model's response, the estimator's), for
  ``following_velocity_hold_s``. The commands are known, so what the drone should be doing is too.

Once one trips, the verdict is HOVER for ``following_hover_s`` and then LAND, latched until the
drone is on the ground, so the reason stays in the log however the readings change after the hover.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controller.messages import FlightPhase, FloatArray, Telemetry
from controller.planning.quantised import HALF_CELL_MPS, beyond_cells
from controller.profile import SafetyProfile

AXES = ("right", "forward", "up")


Vector = Sequence[float] | FloatArray


@dataclass(frozen=True, slots=True)
class _Sample:
    t_s: float
    commanded_mps: tuple[float, ...]
    measured_mps: tuple[float, ...]


def _floats(vector: Vector) -> tuple[float, ...]:
    """A three-vector as plain floats: the guard runs every tick, where numpy's cost per call is the work."""
    if isinstance(vector, np.ndarray):  # the estimate, the plan's reference, the commands
        return tuple(vector.tolist())
    if isinstance(vector, tuple):
        return vector
    return tuple(float(value) for value in vector)


class FollowingGuard:
    """Latches the first sign that the drone does not follow; ``check`` gives the (level name, reason) to apply."""

    def __init__(self, safety: SafetyProfile) -> None:
        self.safety = safety
        self._tripped_s: float | None = None
        self._reason = ""
        self._off_plan_since_s: float | None = None
        self._still_since_s: float | None = None
        self._off_response_since_s: float | None = None
        self._samples: deque[_Sample] = deque()
        self._last_telemetry_s: float | None = None
        self._wrong_sign_reason: str | None = None  # the verdict on the window as it is (None: not judged)

    def reset(self) -> None:
        """On the ground: forget everything (the next flight starts clean)."""
        self._tripped_s = self._off_plan_since_s = self._still_since_s = self._last_telemetry_s = None
        self._off_response_since_s = None
        self._reason = ""
        self._wrong_sign_reason = None
        self._samples.clear()

    def check(
        self,
        now_s: float,
        telemetry: Telemetry | None,
        fresh: bool,
        estimate_m: FloatArray | None,
        reference_m: FloatArray | None,
        commanded_mps: FloatArray | None,
        expected_mps: FloatArray | None = None,
    ) -> tuple[str, str] | None:
        """``("hover" | "land", reason)`` once tripped, else None. Call every tick while airborne.

        ``fresh``: the telemetry is recent enough to judge by (the supervisor's ``fresh``); ``expected_mps``:
        the velocity the commands sent should produce at the telemetry's time.
        """
        if self._tripped_s is None:
            reason = self._look(now_s, telemetry, fresh, estimate_m, reference_m, commanded_mps, expected_mps)
            if reason:
                self._tripped_s, self._reason = now_s, reason
        if self._tripped_s is None:
            return None
        if now_s - self._tripped_s < self.safety.following_hover_s:
            return "hover", f"{self._reason}: hovering"
        return "land", f"{self._reason}: landing"

    def _look(
        self,
        now_s: float,
        telemetry: Telemetry | None,
        fresh: bool,
        estimate_m: FloatArray | None,
        reference_m: FloatArray | None,
        commanded_mps: FloatArray | None,
        expected_mps: FloatArray | None,
    ) -> str:
        s = self.safety
        if telemetry is None or not fresh:
            self._off_plan_since_s = self._still_since_s = self._off_response_since_s = None  # the telemetry guards
            return ""
        flying_a_plan = reference_m is not None and telemetry.phase is FlightPhase.FLYING
        measured = telemetry.velocity_mps  # plain floats already
        off_response = self._off_response(now_s, measured, expected_mps if flying_a_plan else None)
        if off_response:
            return off_response
        if estimate_m is not None and reference_m is not None:
            error_m = math.dist(_floats(estimate_m), _floats(reference_m))
            if error_m > s.following_error_max_m:
                self._off_plan_since_s = self._off_plan_since_s if self._off_plan_since_s is not None else now_s
                if now_s - self._off_plan_since_s >= s.following_hold_s:
                    return f"not following the plan: {error_m:.2f} m off it for {now_s - self._off_plan_since_s:.1f} s"
            else:
                self._off_plan_since_s = None
        else:
            self._off_plan_since_s = None
        if commanded_mps is None:
            self._still_since_s = None
            self._samples.clear()
            self._wrong_sign_reason = None
            return ""
        commanded = _floats(commanded_mps)
        commanded_speed, measured_speed = math.hypot(*commanded), math.hypot(*measured)
        if commanded_speed >= s.following_min_command_mps and measured_speed < s.following_min_measured_mps:
            self._still_since_s = self._still_since_s if self._still_since_s is not None else now_s
            if now_s - self._still_since_s >= s.following_hold_s:
                return (
                    f"not following commands: {commanded_speed:.2f} m/s commanded, {measured_speed:.2f} m/s measured "
                    f"for {now_s - self._still_since_s:.1f} s"
                )
        else:
            self._still_since_s = None
        return self._wrong_sign(now_s, telemetry, commanded, measured)

    def _off_response(self, now_s: float, reported: tuple[float, ...], expected_mps: FloatArray | None) -> str:
        """The ``reported`` velocity far outside its cell from the commands' expected response, for the hold."""
        s = self.safety
        if expected_mps is None:
            self._off_response_since_s = None
            return ""
        expected = _floats(expected_mps)
        beyond_x, beyond_y, beyond_z = beyond_cells(expected, reported, HALF_CELL_MPS)
        beyond = [abs(beyond_x), abs(beyond_y), abs(beyond_z)]
        axis = beyond.index(max(beyond))
        if beyond[axis] <= s.following_velocity_error_mps:
            self._off_response_since_s = None
            return ""
        since_s = self._off_response_since_s = (
            self._off_response_since_s if self._off_response_since_s is not None else now_s
        )
        if now_s - since_s < s.following_velocity_hold_s:
            return ""
        opposed = reported[axis] * expected[axis] < 0.0 and abs(reported[axis]) > HALF_CELL_MPS
        return (
            f"not following the commands: {AXES[axis]} velocity {reported[axis]:.2f} m/s reported, "
            f"{expected[axis]:.2f} m/s expected from the commands sent, for {now_s - since_s:.1f} s"
            + (": it opposes them, check the axis convention, backend.tello.velocity_signs" if opposed else "")
        )

    def _wrong_sign(
        self, now_s: float, telemetry: Telemetry, commanded: tuple[float, ...], measured: tuple[float, ...]
    ) -> str:
        """Anti-correlated commanded and measured velocity on a commanded axis, over the window."""
        s = self.safety
        changed = False
        if telemetry.t_s != self._last_telemetry_s:  # one sample per state packet, not per tick
            self._last_telemetry_s = telemetry.t_s
            self._samples.append(_Sample(now_s, commanded, measured))
            changed = True
        while self._samples and now_s - self._samples[0].t_s > s.following_window_s:
            self._samples.popleft()
            changed = True
        count = len(self._samples)
        if count < 5 or now_s - self._samples[0].t_s < 0.8 * s.following_window_s:
            self._wrong_sign_reason = None
            return ""
        if not changed and self._wrong_sign_reason is not None:
            return self._wrong_sign_reason  # the same window: the same verdict (and no work on this tick)
        reason = ""
        for axis, name in enumerate(AXES):
            cc = mm = cm = 0.0
            for sample in self._samples:
                c, m = sample.commanded_mps[axis], sample.measured_mps[axis]
                cc, mm, cm = cc + c * c, mm + m * m, cm + c * m
            c_rms = math.sqrt(cc / count)
            if c_rms < s.following_min_command_mps:
                continue  # not really commanded: nothing to judge on this axis
            m_rms = math.sqrt(mm / count)
            if m_rms < s.following_min_measured_mps:
                continue  # not measured moving: nothing to judge either
            correlation = (cm / count) / (c_rms * m_rms)
            if correlation <= s.following_anticorrelation:
                reason = (
                    f"measured {name} velocity opposes the command (correlation {correlation:.2f} over "
                    f"{s.following_window_s:g} s): check the axis convention, backend.tello.velocity_signs"
                )
                break
        self._wrong_sign_reason = reason
        return reason
