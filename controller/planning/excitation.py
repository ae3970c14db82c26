"""Active sensing of the drift: a small planned wobble where the reports would otherwise say nothing.

The Tello reports ground velocity in whole dm/s (0.01 m/s of noise in the simulator), so a slow drift of a few
mm/s shows only where the flown speed crosses a cell's edge (drift_filter.py). Where a plan holds a
speed in the middle of a cell on an axis (a hover, a cruise, the hop's other axes) every report there
says nothing of the drift. There the tracker aims at the plan plus a zero-mean wobble per horizontal
axis, a sinusoid in velocity whose peaks reach the nearest cell edge (``amplitude = distance to the
edge + EDGE_REACH_MPS``, at most ``control.excitation_max_mps``, at ``control.excitation_hz``): the
reports then fall on the edges, where each says several times what an average one does. The wobble
fades in and out over ``FADE_S`` and is zero where the plan's speed comes near an edge by itself (within
``WINDOW_S`` around an instant: a quarter second, so a plan crossing cells slowly is wobbled between the crossings)
and at the plan's ends.

The aim keeps every limit, velocity, acceleration and jerk, as the plan does: the plan under the wobble is eased
(averaged over a few samples: ruckig's chain of segments chatters in jerk even where it holds a speed), the
wobble's own acceleration and jerk (its fades' included) are capped within ``LIMIT_SHARE`` of the limits, what
still passes a limit on the aim's samples, or takes the aim past the box the plan keeps to (the flight volume less
``volume.wall_margin_m``: a planned flight never trips the geofence), is cut back around it, and a wobble the
limits leave short of the edge is not flown (it would say nothing). The score and the guards keep the plan itself
(``ClosedLoopTracker.reference_m``): the wobble's position cost, at most
``excitation_max_mps / (2 pi excitation_hz)``, is counted as tracking error.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

from controller.messages import FlightPlan, FloatArray, frozen_array
from controller.planning.limit_use import derivative_readings
from controller.planning.quantised import HALF_CELL_MPS, VELOCITY_STEP_MPS
from controller.planning.volume import box_bounds, wall_margin_m
from controller.profile import Profile

EXCITED_AXES = 2  # right, forward: the height is measured outright
EDGE_REACH_MPS = 0.007  # the wobble's peak passes the edge by this much (the report's noise: 0.01 m/s)
QUIET_EDGE_MPS = 0.015  # a plan speed nearer an edge than this within the window says enough by itself
WINDOW_S = 0.25  # ... judged over this window around each instant (the reports' information peaks at about it)
FADE_S = 0.5  # the wobble's amplitude is smoothed over this long (none is wanted within twice it of the ends)
LIMIT_SHARE = 0.95  # the aim stays within this share of each limit (or within the eased plan's own, past it)
DERIVATIVE_REACH = 3  # samples either side that a sample's aim reads the amplitude at (two gradients, a difference)
EASE_SAMPLES = 3  # the plan under the wobble is averaged over this many samples, twice (0.25 s in all at 20 Hz)
CUT_BACK_PASSES = 8  # the wobble is cut back around what passes a limit this often at most, then dropped on that axis
PHASE_RAD = (0.0, 0.5 * math.pi)  # per axis: the two wobbles a quarter period apart

Flags = NDArray[np.bool_]
Motion = tuple[FloatArray, FloatArray, FloatArray]  # position, velocity, acceleration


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


def _windowed_max(values: FloatArray, count: int) -> FloatArray:
    """The largest value within ``count`` samples centred on each one."""
    return -_windowed_min(-values, count)


def _windowed_min(values: FloatArray, count: int) -> FloatArray:
    """The smallest value within ``count`` samples centred on each one (the ends padded with their own value)."""
    if count <= 1:
        return values
    half = count // 2
    padded = np.concatenate([np.full(half, values[0]), values, np.full(count - 1 - half, values[-1])])
    return np.asarray(sliding_window_view(padded, count).min(axis=1))


def _eased(plan: FlightPlan) -> Motion:
    """The plan's position, velocity and acceleration with the horizontal axes averaged over ``EASE_SAMPLES`` twice
    (the ends held): the chain of ruckig segments chatters in jerk even where it holds a speed, and the average
    leaves that jerk to the wobble. An average keeps every limit and the volume (it mixes samples that keep them)."""
    arrays = [
        np.array(values, dtype=np.float64) for values in (plan.position_m, plan.velocity_mps, plan.acceleration_mps2)
    ]
    if EASE_SAMPLES <= 1 or len(plan.t_s) < 3:
        return arrays[0], arrays[1], arrays[2]
    kernel = np.full(EASE_SAMPLES, 1.0 / EASE_SAMPLES)
    pad = EASE_SAMPLES
    for values in arrays:
        for axis in range(EXCITED_AXES):
            column = values[:, axis]
            for _ in range(2):
                padded = np.concatenate([np.full(pad, column[0]), column, np.full(pad, column[-1])])
                column = np.convolve(padded, kernel, mode="same")[pad:-pad]
            values[:, axis] = column
    return arrays[0], arrays[1], arrays[2]


def _wobble(amplitude: FloatArray, phase_rad: FloatArray, omega: float, dt_s: float) -> Motion:
    """One axis's wobble of velocity amplitude ``amplitude``: its (position, velocity, acceleration) offsets."""
    da = np.gradient(amplitude, dt_s)
    dda = np.gradient(da, dt_s)
    sin, cos = np.sin(phase_rad), np.cos(phase_rad)
    # offset = a sin / omega: its velocity a cos + a' sin / omega, its acceleration by the same rule
    return (
        amplitude * sin / omega,
        amplitude * cos + da * sin / omega,
        -amplitude * omega * sin + 2.0 * da * cos + dda * sin / omega,
    )


@lru_cache(maxsize=8)
def fade_factor(omega: float, dt_s: float, fade: int) -> float:
    """How much more jerk than a steady wobble's ``A omega^2`` one of amplitude ``A`` asks while it fades in or out
    (a step smoothed as every amplitude is, at a few phases): the speed of the fade adds to it."""
    step = np.concatenate([np.zeros(3 * fade), np.ones(6 * fade), np.zeros(3 * fade)])  # in and out
    t_s = np.arange(len(step), dtype=np.float64) * dt_s
    phases = np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)
    worst = max(
        float(np.abs(np.diff(_wobble(_smoothed(step, fade), omega * t_s + shift, omega, dt_s)[2])).max()) / dt_s
        for shift in phases
    )
    steady = float(np.abs(np.diff(_wobble(np.ones(len(step)), omega * t_s, omega, dt_s)[2])).max()) / dt_s
    return max(worst / steady, 1.0)


def _passes(aimed: FloatArray, base: FloatArray, limit: float) -> Flags:
    """Where the aim's reading passes ``LIMIT_SHARE`` of ``limit`` and the base's own (the wobble may not add to a
    base already past the share)."""
    return np.asarray(np.abs(aimed) > np.maximum(LIMIT_SHARE * limit, np.abs(base)) + 1e-9)


def _over_limits(
    base: Motion, wobble: Motion, limits: tuple[float, float, float], bounds_m: tuple[float, float], dt_s: float
) -> Flags:
    """Per sample of one axis, True where base + wobble passes a limit (velocity, acceleration, jerk), each read
    from its samples and from the differences of the samples one order below, as the tracker flies them, or
    leaves ``bounds_m`` (low, high) farther than the base itself does."""
    p, v, a = base
    aim_p, aim_v, aim_a = p + wobble[0], v + wobble[1], a + wobble[2]
    low_m, high_m = bounds_m
    over = (aim_p < np.minimum(low_m, p) - 1e-9) | (aim_p > np.maximum(high_m, p) + 1e-9)
    aimed_readings = derivative_readings(aim_p, aim_v, aim_a, dt_s)
    for limit, aimed_order, base_order in zip(limits, aimed_readings, derivative_readings(p, v, a, dt_s), strict=True):
        for aimed, base_reading in zip(aimed_order, base_order, strict=True):
            passes = _passes(aimed, base_reading, limit)
            span = len(over) - len(passes)  # a reading k values short spans k + 1 samples: each is marked
            for shift in range(span + 1):
                over[shift : shift + len(passes)] |= passes
    return over


def _excitation(plan: FlightPlan, profile: Profile) -> tuple[Motion, FloatArray]:
    """The aim (the eased plan plus the wobble: position, velocity, acceleration) and the wobble's amplitude per
    sample and horizontal axis, (N, 2)."""
    control, limits = profile.control, profile.limits
    count = len(plan.t_s)
    amplitude = np.zeros((count, EXCITED_AXES))
    base = _eased(plan)
    if control.excitation_max_mps <= 0.0 or count < 3:
        return base, amplitude
    omega = 2.0 * math.pi * control.excitation_hz
    window = max(round(WINDOW_S / plan.dt_s), 1)
    fade = max(round(FADE_S / plan.dt_s), 1)
    reach = fade + DERIVATIVE_REACH  # the samples of ``wanted`` a sample's aim depends on, either side
    phase: FloatArray = omega * np.asarray(plan.t_s, dtype=np.float64)
    low_m, high_m = box_bounds(profile.flight_volume, wall_margin_m(profile))  # the box the plan keeps to
    # the wobble's own acceleration and jerk within the limits' share, its fades' included
    fades = fade_factor(omega, plan.dt_s, fade)
    own = [
        LIMIT_SHARE * min(limits.max_acceleration_mps2[axis] / omega, limits.max_jerk_mps3[axis] / (fades * omega**2))
        for axis in range(EXCITED_AXES)
    ]
    for axis in range(EXCITED_AXES):
        speed = base[1][:, axis]
        distance = edge_distance_mps(speed)
        quiet = _windowed_min(distance, window) > QUIET_EDGE_MPS
        wanted = np.where(quiet, np.minimum(distance + EDGE_REACH_MPS, control.excitation_max_mps), 0.0)
        room = np.minimum(LIMIT_SHARE * limits.max_velocity_mps[axis] - np.abs(speed), own[axis])
        wanted = np.where(room >= distance, np.minimum(wanted, room), 0.0)  # (short of the edge it says nothing)
        wanted[: 2 * fade] = wanted[-2 * fade :] = 0.0  # zero, and still, at both ends of the plan
        axis_base = (base[0][:, axis], base[1][:, axis], base[2][:, axis])
        axis_limits = (limits.max_velocity_mps[axis], limits.max_acceleration_mps2[axis], limits.max_jerk_mps3[axis])
        bounds_m = (float(low_m[axis]), float(high_m[axis]))
        for _ in range(CUT_BACK_PASSES):
            amplitude[:, axis] = _smoothed(wanted, fade)
            wobble = _wobble(amplitude[:, axis], phase + PHASE_RAD[axis], omega, plan.dt_s)
            over = _over_limits(axis_base, wobble, axis_limits, bounds_m, plan.dt_s)
            if not over.any():
                break
            wanted[_windowed_max(over.astype(np.float64), 2 * reach + 1) > 0.0] = 0.0  # and what it reaches
        else:
            amplitude[:, axis] = 0.0
            continue
        for aimed, offset in zip(base, wobble, strict=True):
            aimed[:, axis] += offset
    return base, amplitude


def excitation_amplitude_mps(plan: FlightPlan, profile: Profile) -> FloatArray:
    """The wobble's velocity amplitude per sample and horizontal axis, (N, 2): the tests' view of it (the tracker
    flies ``with_excitation``, which adds the wobble of this amplitude)."""
    return _excitation(plan, profile)[1]


def with_excitation(plan: FlightPlan, profile: Profile) -> FlightPlan:
    """The eased ``plan`` with the wobble added to its horizontal position, velocity and acceleration (``plan``
    itself when there is none)."""
    (position, velocity, acceleration), amplitude = _excitation(plan, profile)
    if not amplitude.any():
        return plan
    return FlightPlan(
        dt_s=plan.dt_s,
        t_s=plan.t_s,
        position_m=frozen_array(position, (-1, 3)),
        velocity_mps=frozen_array(velocity, (-1, 3)),
        acceleration_mps2=frozen_array(acceleration, (-1, 3)),
        scale=plan.scale,
        notes=plan.notes,
    )
