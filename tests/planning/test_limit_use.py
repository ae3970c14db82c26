"""The limit-use reading: a plan's peak velocity, acceleration and jerk as shares of the limits, from its samples."""

from __future__ import annotations

import math

import numpy as np
import pytest
from planning_paths import shape

from controller.messages import FlightPlan, frozen_array
from controller.planning.limit_use import limit_use
from controller.planning.planner import make_plan
from controller.profile import LimitsProfile, Profile

DT_S = 0.05
LIMITS = LimitsProfile(max_velocity_mps=(0.5, 0.5, 0.4), max_acceleration_mps2=(1.0, 1.0, 0.8),
                       max_jerk_mps3=(4.0, 4.0, 3.0))  # fmt: skip


def sway(amplitude_mps: float, hz: float, velocity_only: bool = False) -> FlightPlan:
    """A sinusoid in velocity on the right axis (its position and acceleration exact, or the acceleration left 0)."""
    t_s = np.arange(201) * DT_S
    omega = 2 * math.pi * hz
    zero = 0 * t_s
    position = np.column_stack([amplitude_mps * np.sin(omega * t_s) / omega, zero, zero + 0.8])
    velocity = np.column_stack([amplitude_mps * np.cos(omega * t_s), zero, zero])
    acceleration = np.column_stack(
        [zero if velocity_only else -amplitude_mps * omega * np.sin(omega * t_s), zero, zero]
    )
    return FlightPlan(
        DT_S, frozen_array(t_s), frozen_array(position), frozen_array(velocity), frozen_array(acceleration)
    )


def test_that_a_sinusoid_reads_its_own_peaks_within_the_sampling_s_few_per_cent() -> None:
    amplitude, hz = 0.06, 1.5
    omega = 2 * math.pi * hz
    use = limit_use(sway(amplitude, hz), LIMITS)
    assert use.velocity[0] == pytest.approx(amplitude / 0.5, rel=1e-6)  # the samples' own peak
    assert use.acceleration[0] == pytest.approx(amplitude * omega / 1.0, rel=1e-6)
    # the jerk, A omega^2 = 5.3 m/s^3, read from differences over 0.05 s: an average, at most a few per cent under
    assert 0.97 * amplitude * omega**2 / 4.0 < use.jerk[0] <= amplitude * omega**2 / 4.0
    assert use.velocity[1:].max() == use.acceleration[1:].max() == use.jerk[1:].max() == 0.0
    assert use.worst == pytest.approx(use.jerk[0])


def test_that_accelerations_the_velocities_do_not_show_are_read_from_the_velocities() -> None:
    """A plan whose acceleration samples say 0 is still read from its velocities' differences."""
    amplitude, hz = 0.06, 1.5
    use = limit_use(sway(amplitude, hz, velocity_only=True), LIMITS)
    assert use.acceleration[0] > 0.95 * amplitude * 2 * math.pi * hz
    assert use.jerk[0] > 0.95 * amplitude * (2 * math.pi * hz) ** 2 / 4.0


@pytest.mark.parametrize("name", ["figure8", "star", "spiral"])
def test_that_a_planned_path_reads_within_every_limit(name: str) -> None:
    """Ruckig's plans keep every limit, and the reading (differences are averages) never reads them past it."""
    profile = Profile()
    use = limit_use(make_plan(shape(name), profile), profile.limits)
    assert use.worst <= 1.0 + 1e-6
    assert use.jerk.max() > 0.9  # (a plan that uses its jerk: the reading is not trivially low)
