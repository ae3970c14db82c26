"""How faithfully and safely a plan was flown, from the ticks of the loop that flew it.

The daemon hands every tick to a ``TrackingRecorder``; while a plan is being tracked on a backend that
knows the truth (the simulator), the tick's reference, the true position and velocity, the estimate and
the command sent become one row. ``score_flight`` compares truth with plan, never the estimate with the
plan, so ``handpilot run`` and ``handpilot fly`` of the same plan report the same figure: they are one loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.messages import FloatArray, Vector3, VelocitySetpoint
from controller.planning.volume import outside_box
from controller.profile import Profile

LIMIT_TOLERANCE = 0.05  # a flown speed counts as a violation above (1 + this) x the axis limit
_UNKNOWN: Vector3 = (math.nan, math.nan, math.nan)  # a row's truth (or estimate) where there is none
_AT_REST: Vector3 = (0.0, 0.0, 0.0)  # a row's command where none was sent
Row = tuple[float, Vector3, FloatArray | Vector3, FloatArray | Vector3, Vector3, Vector3]


@dataclass(frozen=True, slots=True)
class FlownPath:
    """Per control tick while tracking: time since its plan started, reference, truth, estimate, command."""

    t_s: FloatArray
    planned_m: FloatArray
    flown_m: FloatArray
    flown_velocity_mps: FloatArray
    estimate_m: FloatArray
    command_mps: FloatArray


@dataclass(frozen=True, slots=True)
class FlightScore:
    """How faithfully and safely the plans were flown (truth against plan), over every plan flown.

    The ``estimate_*`` figures split the error: the tracker against the flight's estimate (what any
    controller with the Tello's telemetry can correct) and the estimate's distance from the truth at
    the end (the simulator's slow drift, which that telemetry cannot see; docs/simulator.md).
    """

    duration_s: float
    tracking_rmse_m: float
    max_error_m: float
    final_error_m: float
    max_speed_mps: tuple[float, float, float]
    limit_violations: int
    geofence_breaches: int
    estimate_tracking_rmse_m: float = float("nan")
    estimate_error_final_m: float = float("nan")

    def as_json(self) -> dict[str, Any]:
        return {
            "duration_s": round(self.duration_s, 3),
            "tracking_rmse_m": _rounded_or_none(self.tracking_rmse_m),
            "max_error_m": _rounded_or_none(self.max_error_m),
            "final_error_m": _rounded_or_none(self.final_error_m),
            "max_speed_mps": [_rounded_or_none(v) for v in self.max_speed_mps],
            "limit_violations": self.limit_violations,
            "geofence_breaches": self.geofence_breaches,
            "estimate_tracking_rmse_m": _rounded_or_none(self.estimate_tracking_rmse_m),
            "estimate_error_final_m": _rounded_or_none(self.estimate_error_final_m),
        }


def _rounded_or_none(value: float) -> float | None:
    return round(value, 4) if np.isfinite(value) else None


def _rms(values: FloatArray) -> float:
    return float(np.sqrt(np.mean(values**2))) if len(values) else float("nan")


def score_flight(path: FlownPath, profile: Profile) -> FlightScore:
    """Errors of truth against plan; violations of the velocity limits and of the flight volume."""
    error = np.linalg.norm(path.flown_m - path.planned_m, axis=1)
    speed = np.abs(path.flown_velocity_mps)
    over = speed > np.array(profile.limits.max_velocity_mps) * (1.0 + LIMIT_TOLERANCE)
    known = np.all(np.isfinite(path.estimate_m), axis=1)
    estimate_error = np.linalg.norm(path.estimate_m[known] - path.planned_m[known], axis=1)
    truth = np.all(np.isfinite(path.flown_m), axis=1)
    restarts = np.flatnonzero(np.diff(path.t_s) < 0.0) + 1  # each plan's clock starts at 0
    spans = [float(seg[-1] - seg[0]) for seg in np.split(path.t_s, restarts) if len(seg)]
    last = len(path.t_s) - 1
    return FlightScore(
        duration_s=sum(spans),
        tracking_rmse_m=_rms(error[truth]),
        max_error_m=float(error[truth].max()) if truth.any() else float("nan"),
        final_error_m=float(error[last]) if len(error) else float("nan"),
        max_speed_mps=tuple(float(speed[truth, k].max()) if truth.any() else float("nan") for k in range(3)),  # type: ignore[arg-type]  # three axes
        limit_violations=int(np.any(over[truth], axis=1).sum()),
        geofence_breaches=int(outside_box(path.flown_m[truth], profile.flight_volume).sum()),
        estimate_tracking_rmse_m=_rms(estimate_error),
        estimate_error_final_m=float(np.linalg.norm(path.estimate_m[last] - path.flown_m[last]))
        if len(known) and known[last] and truth[last]
        else float("nan"),
    )


class TrackingRecorder:
    """Collects one row per tick while a plan is tracked (the truth is NaN on a drone that cannot give it).

    A row keeps the tick's values as they came (each tick's are its own: tuples, and the backend's fresh truth
    arrays or floats); ``path`` makes the arrays, once, for the whole flight.
    """

    def __init__(self) -> None:
        self._rows: list[Row] = []

    def add(
        self,
        plan_elapsed_s: float | None,
        reference_m: Vector3 | None,
        truth_m: FloatArray | Vector3 | None,
        truth_velocity_mps: FloatArray | Vector3 | None,
        estimate_m: Vector3 | None,
        sent: VelocitySetpoint | None,
    ) -> None:
        if plan_elapsed_s is None or reference_m is None:
            return
        self._rows.append(
            (
                plan_elapsed_s,
                reference_m,
                _UNKNOWN if truth_m is None else truth_m,
                _UNKNOWN if truth_velocity_mps is None else truth_velocity_mps,
                _UNKNOWN if estimate_m is None else estimate_m,
                _AT_REST if sent is None else (sent.right_mps, sent.forward_mps, sent.up_mps),
            )
        )

    def path(self) -> FlownPath | None:
        """Everything flown against a plan, or None when no plan was tracked."""
        if not self._rows:
            return None
        columns = [np.array(column, dtype=np.float64) for column in zip(*self._rows, strict=True)]
        return FlownPath(*columns)
