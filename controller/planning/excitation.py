"""Active sensing of the drift: a small planned wobble where the reports would otherwise say nothing.

The Tello reports ground velocity in whole dm/s (0.01 m/s of noise in the simulator), so a slow drift of a few
mm/s shows only where the flown speed crosses a cell's edge (drift_filter.py). Where a plan holds a
speed in the middle of a cell on an axis (a hover, a cruise, the hop's other axes) every report there
says nothing of the drift. There the tracker aims at the plan plus a zero-mean wobble per horizontal
axis, a sinusoid in velocity whose peaks reach the nearest cell edge (``amplitude = distance to the
edge + EDGE_REACH_MPS``, at most ``control.excitation_max_mps``, at ``control.excitation_hz``): the
reports then fall on the edges, where each says several times what an average one does. The wobble
fades in and out over ``FADE_S`` and is zero where the plan crosses edges by itself, at the plan's
ends, and where it would take the speed past the velocity limit. The score and the guards keep the
plan without it (``ClosedLoopTracker.reference_m``): its position cost, at most
``excitation_max_mps / (2 pi excitation_hz)``, is counted as tracking error.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from controller.messages import FlightPlan, FloatArray, frozen_array
from controller.planning.quantised import HALF_CELL_MPS, VELOCITY_STEP_MPS
from controller.profile import Profile

EXCITED_AXES = 2  # right, forward: the height is measured outright
EDGE_REACH_MPS = 0.007  # the wobble's peak passes the edge by this much (the report's noise: 0.01 m/s)
QUIET_EDGE_MPS = 0.015  # a plan speed nearer an edge than this within the window says enough by itself
WINDOW_S = 1.0  # ... judged over this window around each instant
FADE_S = 0.5  # the wobble's amplitude is smoothed over this long (and starts and ends at zero)
LIMIT_SHARE = 0.95  # the plan speed plus the wobble stays within this share of the velocity limit
PHASE_RAD = (0.0, 0.5 * math.pi)  # per axis: the two wobbles a quarter period apart


def edge_distance_mps(velocity_mps: FloatArray) -> FloatArray:
    """How far each speed lies from the nearest edge of its report cell (0 on an edge, half a step mid-cell)."""
    within = np.mod(velocity_mps + HALF_CELL_MPS, VELOCITY_STEP_MPS) - HALF_CELL_MPS  # -half .. half about the middle
    return HALF_CELL_MPS - np.abs(within)


def _smoothed(values: FloatArray, count: int) -> FloatArray:
    """A centred moving average over ``count`` samples, taken twice (a triangle: no kink), zero beyond the ends."""
    if count <= 1:
        return values
    kernel = np.full(count, 1.0 / count)
    return np.convolve(np.convolve(values, kernel, mode="same"), kernel, mode="same")


def _windowed_min(values: FloatArray, count: int) -> FloatArray:
    """The smallest value within ``count`` samples centred on each one (the ends padded with their own value)."""
    if count <= 1:
        return values
    half = count // 2
    padded = np.concatenate([np.full(half, values[0]), values, np.full(count - 1 - half, values[-1])])
    return np.asarray(sliding_window_view(padded, count).min(axis=1))


def excitation_amplitude_mps(plan: FlightPlan, profile: Profile) -> FloatArray:
    """The wobble's velocity amplitude per sample and horizontal axis, (N, 2)."""
    control = profile.control
    count = len(plan.t_s)
    amplitude = np.zeros((count, EXCITED_AXES))
    if control.excitation_max_mps <= 0.0 or count < 3:
        return amplitude
    window = max(round(WINDOW_S / plan.dt_s), 1)
    fade = max(round(FADE_S / plan.dt_s), 1)
    ramp = np.clip(np.arange(count) * plan.dt_s / FADE_S, 0.0, 1.0)
    ends = 0.5 - 0.5 * np.cos(np.pi * np.minimum(ramp, ramp[::-1]))  # from zero at both ends of the plan, smoothly
    for axis in range(EXCITED_AXES):
        speed = plan.velocity_mps[:, axis]
        distance = edge_distance_mps(speed)
        quiet = _windowed_min(distance, window) > QUIET_EDGE_MPS
        wanted = np.where(quiet, np.minimum(distance + EDGE_REACH_MPS, control.excitation_max_mps), 0.0)
        room = LIMIT_SHARE * profile.limits.max_velocity_mps[axis] - np.abs(speed)
        wanted = np.clip(np.minimum(wanted, room), 0.0, None)
        amplitude[:, axis] = _smoothed(wanted, fade) * ends
    return amplitude


def with_excitation(plan: FlightPlan, profile: Profile) -> FlightPlan:
    """``plan`` with the wobble added to its horizontal position, velocity and acceleration (``plan`` when off)."""
    amplitude = excitation_amplitude_mps(plan, profile)
    if not amplitude.any():
        return plan
    omega = 2.0 * math.pi * profile.control.excitation_hz
    position = np.array(plan.position_m, dtype=np.float64)
    velocity = np.array(plan.velocity_mps, dtype=np.float64)
    acceleration = np.array(plan.acceleration_mps2, dtype=np.float64)
    t_s = np.asarray(plan.t_s, dtype=np.float64)
    for axis in range(EXCITED_AXES):
        a = amplitude[:, axis]
        da = np.gradient(a, plan.dt_s)
        dda = np.gradient(da, plan.dt_s)
        phase = omega * t_s + PHASE_RAD[axis]
        sin, cos = np.sin(phase), np.cos(phase)
        # offset = a sin / omega: its velocity a cos + a' sin / omega, its acceleration by the same rule
        position[:, axis] += a * sin / omega
        velocity[:, axis] += a * cos + da * sin / omega
        acceleration[:, axis] += -a * omega * sin + 2.0 * da * cos + dda * sin / omega
    return FlightPlan(
        dt_s=plan.dt_s,
        t_s=plan.t_s,
        position_m=frozen_array(position, (-1, 3)),
        velocity_mps=frozen_array(velocity, (-1, 3)),
        acceleration_mps2=frozen_array(acceleration, (-1, 3)),
        scale=plan.scale,
        notes=plan.notes,
    )
