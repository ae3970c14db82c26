"""Active sensing of the drift: a small planned wobble where the reports would otherwise say nothing.

The Tello reports ground velocity in whole dm/s (0.01 m/s of noise in the simulator), so a slow drift of a few
mm/s shows only where the flown speed crosses a cell's edge (drift_filter.py). Where a plan holds a
speed in the middle of a cell on an axis (a hover, a cruise, the hop's other axes) every report there
says nothing of the drift. There the tracker aims at the plan plus a zero-mean wobble per horizontal
axis, a sinusoid in velocity whose peaks reach the nearest cell edge (``amplitude = distance to the
edge + EDGE_REACH_MPS``, at most ``control.excitation_max_mps``, at ``control.excitation_hz``): the
reports then fall on the edges, where each says several times what an average one does. The wobble
fades in and out over ``FADE_S`` and is zero where the plan crosses edges by itself and at the plan's
ends. Per axis its amplitude A keeps the plan plus the wobble within ``LIMIT_SHARE`` of each limit:
velocity (A), acceleration (A 2 pi f) and jerk (A (2 pi f)^2). A fade adds to the acceleration and
jerk (the amplitude's own rate of change: up to 90 % more jerk at 1.3 Hz), so the aim itself is then
checked, difference by difference as the samples give it, and the amplitude eased where it would pass
a limit (``_within_limits``). The score and the guards keep the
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
LIMIT_SHARE = 0.95  # the plan plus the wobble is aimed within this share of each limit (velocity, acceleration, jerk)
NUMERIC_REACH = 3  # samples either side a sample's amplitude reaches into the aim's jerk (two gradients, a difference)
EASING_PASSES = 4  # the fades eased at most this often before the whole wobble is scaled down to fit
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


def _wobble(amplitude: FloatArray, phase_rad: FloatArray, omega: float, dt_s: float) -> tuple[FloatArray, ...]:
    """One axis's wobble, amplitude ``amplitude`` in velocity: its (position, velocity, acceleration)."""
    da = np.gradient(amplitude, dt_s)
    dda = np.gradient(da, dt_s)
    sin, cos = np.sin(phase_rad), np.cos(phase_rad)
    # offset = a sin / omega: its velocity a cos + a' sin / omega, its acceleration by the same rule
    return (
        amplitude * sin / omega,
        amplitude * cos + da * sin / omega,
        -amplitude * omega * sin + 2.0 * da * cos + dda * sin / omega,
    )


def _fit(plan_values: FloatArray, wobble_values: FloatArray, limit: float) -> FloatArray:
    """Per sample the share (0-1) of the wobble that keeps plan + wobble within ``limit`` (or within the plan's own
    value, where the plan alone reaches it: the wobble may not add to it)."""
    ceiling = np.maximum(limit, np.abs(plan_values))
    over = np.abs(plan_values + wobble_values) > ceiling + 1e-9  # (no rounding noise)
    share = np.ones(len(plan_values))
    share[over] = np.clip((ceiling[over] - np.abs(plan_values[over])) / np.abs(wobble_values[over]), 0.0, 1.0)
    return share


def _within_limits(amplitude: FloatArray, plan: FlightPlan, axis: int, profile: Profile, fade: int) -> FloatArray:
    """``amplitude`` eased where the aim (plan + wobble) would pass a limit: the fades' own acceleration and jerk.
    The share that fits, its least within the smoothing's reach, smoothed, eases it; a few passes, then whatever
    still does not fit scales the whole wobble (which scales its velocity, acceleration and jerk alike)."""
    limits, omega = profile.limits, 2.0 * math.pi * profile.control.excitation_hz
    phase = omega * np.asarray(plan.t_s) + PHASE_RAD[axis]
    velocity, acceleration = plan.velocity_mps[:, axis], plan.acceleration_mps2[:, axis]
    jerk = np.diff(acceleration) / plan.dt_s

    def share(a: FloatArray) -> FloatArray:
        _, wobble_v, wobble_a = _wobble(a, phase, omega, plan.dt_s)
        by_jerk = _fit(jerk, np.diff(wobble_a) / plan.dt_s, limits.max_jerk_mps3[axis])  # between samples
        return np.asarray(
            np.minimum.reduce(
                [
                    _fit(velocity, wobble_v, limits.max_velocity_mps[axis]),
                    _fit(acceleration, wobble_a, limits.max_acceleration_mps2[axis]),
                    np.concatenate([by_jerk, [1.0]]),
                    np.concatenate([[1.0], by_jerk]),
                ]
            )
        )

    for _ in range(EASING_PASSES):
        fits = share(amplitude)
        if fits.min() >= 1.0:
            return amplitude
        eased = np.minimum(_smoothed(_windowed_min(fits, 2 * (fade + NUMERIC_REACH)), fade), 1.0)
        amplitude = amplitude * eased**2  # (squared: the easing itself adds curvature, so ease past the fit)
    return amplitude * float(share(amplitude).min())


def excitation_amplitude_mps(plan: FlightPlan, profile: Profile) -> FloatArray:
    """The wobble's velocity amplitude per sample and horizontal axis, (N, 2)."""
    control, limits = profile.control, profile.limits
    count = len(plan.t_s)
    amplitude = np.zeros((count, EXCITED_AXES))
    if control.excitation_max_mps <= 0.0 or count < 3:
        return amplitude
    omega = 2.0 * math.pi * control.excitation_hz
    window = max(round(WINDOW_S / plan.dt_s), 1)
    fade = max(round(FADE_S / plan.dt_s), 1)
    ramp = np.clip(np.arange(count) * plan.dt_s / FADE_S, 0.0, 1.0)
    ends = 0.5 - 0.5 * np.cos(np.pi * np.minimum(ramp, ramp[::-1]))  # from zero at both ends of the plan, smoothly
    for axis in range(EXCITED_AXES):
        speed = plan.velocity_mps[:, axis]
        acceleration = plan.acceleration_mps2[:, axis]
        jerk = np.abs(np.diff(acceleration, prepend=acceleration[0], append=acceleration[-1])) / plan.dt_s
        distance = edge_distance_mps(speed)
        quiet = _windowed_min(distance, window) > QUIET_EDGE_MPS
        wanted = np.where(quiet, np.minimum(distance + EDGE_REACH_MPS, control.excitation_max_mps), 0.0)
        room = np.minimum.reduce(  # the steady wobble's velocity, acceleration and jerk within the limits' share
            [
                LIMIT_SHARE * limits.max_velocity_mps[axis] - np.abs(speed),
                (LIMIT_SHARE * limits.max_acceleration_mps2[axis] - np.abs(acceleration)) / omega,
                (LIMIT_SHARE * limits.max_jerk_mps3[axis] - np.maximum(jerk[:-1], jerk[1:])) / omega**2,
            ]
        )
        reach = 2 * (fade + NUMERIC_REACH)  # the smoothing lifts no sample past its room, nor do the derivatives
        wanted = np.clip(np.minimum(wanted, _windowed_min(room, reach)), 0.0, None)
        amplitude[:, axis] = _within_limits(_smoothed(wanted, fade) * ends, plan, axis, profile, fade)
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
    phase = omega * np.asarray(plan.t_s, dtype=np.float64)
    for axis in range(EXCITED_AXES):
        offset, wobble_v, wobble_a = _wobble(amplitude[:, axis], phase + PHASE_RAD[axis], omega, plan.dt_s)
        position[:, axis] += offset
        velocity[:, axis] += wobble_v
        acceleration[:, axis] += wobble_a
    return FlightPlan(
        dt_s=plan.dt_s,
        t_s=plan.t_s,
        position_m=frozen_array(position, (-1, 3)),
        velocity_mps=frozen_array(velocity, (-1, 3)),
        acceleration_mps2=frozen_array(acceleration, (-1, 3)),
        scale=plan.scale,
        notes=plan.notes,
    )
