"""How much of each motion limit a plan asks for: its peak velocity, acceleration and jerk per axis, as shares.

A measurement of any plan (ruckig's, the tracker's aim with its wobble, a foreign PLAN.json), read from its
samples alone and so independent of how it was made. The tracker reads the positions, the velocities and the
accelerations, so each derivative is read two ways and the larger kept: from its own samples, and from the
differences of the samples one order below (the jerk, which has no samples, from the accelerations' differences
and the velocities' second differences). A difference over a sample step is an average of the derivative over
that step, so a plan whose continuous motion keeps a limit never reads above it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.messages import FlightPlan, FloatArray
from controller.profile import LimitsProfile


@dataclass(frozen=True, slots=True)
class LimitUse:
    """Per axis (right, forward, up), the plan's peak as a share of the limit (1.0: at the limit)."""

    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray

    @property
    def worst(self) -> float:
        """The largest share of any limit on any axis."""
        return float(max(self.velocity.max(), self.acceleration.max(), self.jerk.max()))


def _peak(*readings: FloatArray) -> FloatArray:
    """Per axis, the largest magnitude over every reading (each (N, 3); an empty one reads 0)."""
    return np.asarray(np.max([np.abs(r).max(axis=0) if len(r) else np.zeros(3) for r in readings], axis=0))


Readings = tuple[FloatArray, ...]


def derivative_readings(
    position: FloatArray, velocity: FloatArray, acceleration: FloatArray, dt_s: float
) -> tuple[Readings, Readings, Readings]:
    """The velocity, acceleration and jerk as the tracker flies them, along the first axis: each from its own
    samples and from the differences of the samples one order below (the jerk from the accelerations' differences
    and the velocities' second differences). A reading of k fewer values than the samples spans k + 1 of them."""
    return (
        (velocity, np.diff(position, axis=0) / dt_s),
        (acceleration, np.diff(velocity, axis=0) / dt_s),
        (np.diff(acceleration, axis=0) / dt_s, np.diff(velocity, n=2, axis=0) / dt_s**2),
    )


def limit_use(plan: FlightPlan, limits: LimitsProfile) -> LimitUse:
    """The peaks of ``plan``'s velocity, acceleration and jerk per axis as shares of ``limits``."""
    readings = derivative_readings(plan.position_m, plan.velocity_mps, plan.acceleration_mps2, plan.dt_s)
    peak_velocity, peak_acceleration, peak_jerk = (_peak(*order) for order in readings)
    return LimitUse(
        velocity=peak_velocity / np.array(limits.max_velocity_mps),
        acceleration=peak_acceleration / np.array(limits.max_acceleration_mps2),
        jerk=peak_jerk / np.array(limits.max_jerk_mps3),
    )
