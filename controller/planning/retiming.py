"""Retime a fitted path within per-axis velocity, acceleration and jerk limits, with ruckig.

Community ruckig has no offline intermediate waypoints (that is a cloud/Pro feature), so this builds
them itself (../shared/notes/libraries.md):
1. a speed profile along the arc length: the drawn speed (``keep-speed``) or none (``time-optimal``),
   capped per axis by the velocity limits through the tangent, by the curvature
   (v <= sqrt(a_lat / kappa)), and by forward/backward acceleration passes, starting and ending at rest;
2. waypoints every ~0.2 s of that profile, each a full state (position, velocity along the tangent,
   tangential plus centripetal acceleration);
3. a chain of ruckig point-to-point segments, each starting at the exact end state of the one
   before and lasting at least the profile's time between its waypoints (``minimum_duration``), so
   ruckig does not sprint ahead of the drawn timing;
4. the chain sampled on the control grid: position, velocity, acceleration every period.
Ruckig keeps every segment inside the limits; the speed profile keeps the chain on the path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Synchronization, Trajectory

from controller.errors import UsageError
from controller.messages import FloatArray
from controller.profile import LimitsProfile

_LIMITS_HINT = (
    "the profile's limits (limits.max_velocity_mps, max_acceleration_mps2, max_jerk_mps3) may be too small for this"
    " path: raise them, or try the other retiming (`handpilot plan --retiming`, the profile's control.retiming)"
)
_APPROACH_HINT = (
    "check the profile's limits (limits.max_velocity_mps, max_acceleration_mps2, max_jerk_mps3) and that the path's"
    " start lies inside the flight volume"
)

Retiming = Literal["keep-speed", "time-optimal"]

VELOCITY_MARGIN = 0.95  # the speed profile stays this fraction under the velocity limit
ACCELERATION_SHARE = 0.5  # of the acceleration limit each for the tangential and the centripetal part
KNOT_SPACING_M = 0.01
MAX_KNOTS = 6000
WAYPOINT_SPACING_S = 0.2
LOOKAHEAD_WAYPOINTS = 4  # how many waypoints ahead a segment may reach
STRETCH_ACCEPTED = 1.2  # a segment up to this many times the profile's time is taken at once
MIN_SPEED_MPS = 0.02  # a pause in the drawing is flown this slowly, not stopped forever
APPROACH_VELOCITY_SHARE = 0.75  # of the velocity limit: the approach is flown before the gain is learned


@dataclass(frozen=True, slots=True)
class RetimedPath:
    """The path sampled every ``dt_s`` from rest to rest."""

    dt_s: float
    t_s: FloatArray
    position_m: FloatArray
    velocity_mps: FloatArray
    acceleration_mps2: FloatArray
    profile_duration_s: float  # the speed profile's own duration (ruckig's chain is never shorter)
    drawn_duration_s: float


def arc_length_m(position_m: FloatArray) -> FloatArray:
    """The distance along the polyline to each of its points, from 0."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(position_m, axis=0), axis=1))])


@dataclass(frozen=True, slots=True)
class SpeedProfile:
    """Knots evenly spaced along the path, with the speed each may be flown at and when it is reached."""

    s_m: FloatArray  # (K,) arc length
    position_m: FloatArray  # (K, 3)
    tangent: FloatArray  # (K, 3) unit
    curvature_per_m: FloatArray  # (K, 3) curvature vector (towards the centre, length 1/radius)
    speed_mps: FloatArray  # (K,) 0 at both ends
    t_s: FloatArray  # (K,) from 0


def speed_profile(position_m: FloatArray, t_s: FloatArray, limits: LimitsProfile, mode: Retiming) -> SpeedProfile:
    """The speed along the path: drawn (keep-speed) or as fast as allowed, within the limits, rest to rest."""
    from scipy.interpolate import CubicSpline  # here, not with the module: half of the daemon's import time

    s_all = arc_length_m(position_m)
    keep = np.concatenate([[True], np.diff(s_all) > 1e-6])
    s_raw, p_raw, t_raw = s_all[keep], position_m[keep], t_s[keep]
    length_m = float(s_raw[-1])
    if len(s_raw) < 2 or length_m <= 1e-4:
        raise UsageError("the path is too short to fly (under 0.1 mm)", "draw a longer path")
    count = int(np.clip(np.ceil(length_m / KNOT_SPACING_M) + 1, 20, MAX_KNOTS))
    s = np.linspace(0.0, length_m, count)
    ds = s[1] - s[0]
    spline = CubicSpline(s_raw, p_raw, bc_type="natural") if len(s_raw) >= 4 else None
    if spline is None:
        points = np.stack([np.interp(s, s_raw, p_raw[:, k]) for k in range(3)], axis=1)
        d1 = np.gradient(points, ds, axis=0)
        d2 = np.gradient(d1, ds, axis=0)
    else:
        points, d1, d2 = spline(s), spline(s, 1), spline(s, 2)
    d1_norm = np.maximum(np.linalg.norm(d1, axis=1), 1e-9)
    tangent = d1 / d1_norm[:, None]
    # curvature vector: the part of d2 normal to the tangent, over |d1|^2
    d2_normal = d2 - np.sum(d2 * tangent, axis=1)[:, None] * tangent
    curvature = d2_normal / d1_norm[:, None] ** 2
    kappa = np.linalg.norm(curvature, axis=1)
    normal = np.where(kappa[:, None] > 1e-9, curvature / np.maximum(kappa, 1e-12)[:, None], 0.0)
    # A sharp corner can turn between two knots: the tangent's turn over each interval bounds the
    # curvature from below, so corners slow down even where the knots straddle them.
    turn_per_m = np.arccos(np.clip(np.sum(tangent[:-1] * tangent[1:], axis=1), -1.0, 1.0)) / ds
    kappa = np.maximum(kappa, np.maximum(np.concatenate([[0.0], turn_per_m]), np.concatenate([turn_per_m, [0.0]])))

    v_max = np.array(limits.max_velocity_mps)
    a_max = np.array(limits.max_acceleration_mps2)
    j_max = np.array(limits.max_jerk_mps3)
    with np.errstate(divide="ignore"):
        axis_cap = VELOCITY_MARGIN * np.min(v_max / np.maximum(np.abs(tangent), 1e-9), axis=1)
        lateral_budget = ACCELERATION_SHARE * np.min(a_max / np.maximum(np.abs(normal), 1e-9), axis=1)
        curve_cap = np.sqrt(lateral_budget / np.maximum(kappa, 1e-9))
        tangential_budget = ACCELERATION_SHARE * np.min(a_max / np.maximum(np.abs(tangent), 1e-9), axis=1)
        # Turning at speed v on curvature kappa rotates the centripetal acceleration: jerk = v^3 kappa^2.
        lateral_jerk_budget = ACCELERATION_SHARE * np.min(j_max / np.maximum(np.abs(normal), 1e-9), axis=1)
        turn_cap = np.cbrt(lateral_jerk_budget / np.maximum(kappa, 1e-9) ** 2)
        tangential_jerk_budget = ACCELERATION_SHARE * np.min(j_max / np.maximum(np.abs(tangent), 1e-9), axis=1)
    cap = np.minimum(np.minimum(axis_cap, curve_cap), turn_cap)
    if mode == "keep-speed":
        t_knots = np.interp(s, s_raw, t_raw)
        interval_speed = ds / np.maximum(np.diff(t_knots), 1e-9)
        drawn = np.empty(count)
        drawn[0], drawn[-1] = interval_speed[0], interval_speed[-1]
        drawn[1:-1] = 0.5 * (interval_speed[:-1] + interval_speed[1:])
        cap = np.minimum(cap, drawn)
    speed = np.maximum(cap, MIN_SPEED_MPS)
    speed[0] = speed[-1] = 0.0
    _accelerate_within(speed, tangential_budget, tangential_jerk_budget, ds)  # forward: speeding up
    back = slice(None, None, -1)
    _accelerate_within(speed[back], tangential_budget[back], tangential_jerk_budget[back], ds)  # backward: braking
    dt = 2.0 * ds / np.maximum(speed[:-1] + speed[1:], 1e-9)
    times = np.concatenate([[0.0], np.cumsum(dt)])
    return SpeedProfile(s, points, tangent, curvature, speed, times)


def _accelerate_within(speed: FloatArray, a_budget: FloatArray, j_budget: FloatArray, ds: float) -> None:
    """One pass along ``speed`` (in place, a view may run backwards): speed up within acceleration and jerk.

    The tangential acceleration may grow by at most ``j_budget * dt`` per knot (dt = ds / v), so the
    profile ramps into and out of its accelerations as ruckig can follow, instead of switching at once.
    """
    acceleration = 0.0
    for i in range(1, len(speed)):
        dt = ds / max(speed[i - 1], MIN_SPEED_MPS)
        allowed = min(float(a_budget[i - 1]), acceleration + float(j_budget[i - 1]) * dt)
        reachable = float(np.sqrt(speed[i - 1] ** 2 + 2.0 * allowed * ds))
        if speed[i] > reachable:
            speed[i] = reachable
            acceleration = allowed
        else:
            acceleration = max((speed[i] ** 2 - speed[i - 1] ** 2) / (2.0 * ds), 0.0)


def retime(
    position_m: FloatArray,
    t_s: FloatArray,
    limits: LimitsProfile,
    rate_hz: float,
    mode: Retiming = "keep-speed",
) -> RetimedPath:
    """The fitted path (drone frame) with its drawn times -> states every 1/rate_hz within the limits."""
    profile = speed_profile(position_m, t_s, limits, mode)
    s, points, speed, times = profile.s_m, profile.position_m, profile.speed_mps, profile.t_s
    tangent, curvature = profile.tangent, profile.curvature_per_m
    ds = s[1] - s[0]
    speed_sq_slope = np.gradient(0.5 * speed**2, ds)  # d(v^2/2)/ds = tangential acceleration
    a_max = np.array(limits.max_acceleration_mps2)
    velocity = speed[:, None] * tangent
    acceleration = speed_sq_slope[:, None] * tangent + speed[:, None] ** 2 * curvature
    acceleration = np.clip(acceleration, -0.9 * a_max, 0.9 * a_max)
    # Ruckig refuses a state whose acceleration must carry the velocity past its limit before the
    # jerk limit can bring it to zero: v + a|a| / (2 j) must stay within +-v_max.
    v_max = np.array(limits.max_velocity_mps)
    j_max = np.array(limits.max_jerk_mps3)
    up_room = np.sqrt(2.0 * j_max * np.maximum(v_max - velocity, 0.0))
    down_room = np.sqrt(2.0 * j_max * np.maximum(v_max + velocity, 0.0))
    acceleration = np.clip(acceleration, -0.9 * down_room, 0.9 * up_room)

    waypoints = [0]
    for i in range(1, len(s) - 1):
        if times[i] - times[waypoints[-1]] >= WAYPOINT_SPACING_S and times[-1] - times[i] >= 0.5 * WAYPOINT_SPACING_S:
            waypoints.append(i)
    waypoints.append(len(s) - 1)
    velocity[-1] = acceleration[-1] = 0.0

    segments = _chain(points, velocity, acceleration, times, waypoints, limits)
    durations = np.array([seg.duration for seg in segments])
    starts = np.concatenate([[0.0], np.cumsum(durations)])
    dt_s = 1.0 / rate_hz
    count = int(np.ceil(starts[-1] / dt_s - 1e-9)) + 1
    grid = np.arange(count, dtype=np.float64) * dt_s
    index = np.clip(np.searchsorted(starts, grid, side="right") - 1, 0, len(segments) - 1)
    out_p = np.empty((count, 3))
    out_v = np.empty((count, 3))
    out_a = np.empty((count, 3))
    for k in range(count):
        segment = segments[index[k]]
        local_s = min(grid[k] - starts[index[k]], segment.duration)
        p, v, a = segment.at_time(local_s)
        out_p[k], out_v[k], out_a[k] = p, v, a
    return RetimedPath(
        dt_s=dt_s,
        t_s=grid,
        position_m=out_p,
        velocity_mps=out_v,
        acceleration_mps2=out_a,
        profile_duration_s=float(times[-1]),
        drawn_duration_s=float(t_s[-1] - t_s[0]),
    )


def approach(start_m: FloatArray, end_m: FloatArray, limits: LimitsProfile, rate_hz: float) -> RetimedPath:
    """A straight flight from rest at ``start_m`` to rest at ``end_m``, sampled every 1/rate_hz.

    One ruckig point-to-point segment, phase-synchronised (so all axes move together, on the
    line), at ``APPROACH_VELOCITY_SHARE`` of the velocity limit and ``ACCELERATION_SHARE`` of the
    acceleration and jerk limits: it is the first motion after takeoff, flown while the tracker
    still assumes the prior velocity gain, so a drone up to a third faster than assumed stays
    within its limits.
    Its duration is stretched to whole control periods by slowing time uniformly (ruckig's
    ``minimum_duration`` would give up the phase synchronisation and leave the line): the last
    sample is ``end_m`` at rest, exactly on the grid, and the path can follow from there.
    """
    otg = Ruckig(3)
    inp = InputParameter(3)
    inp.max_velocity = (APPROACH_VELOCITY_SHARE * np.array(limits.max_velocity_mps)).tolist()
    inp.max_acceleration = (ACCELERATION_SHARE * np.array(limits.max_acceleration_mps2)).tolist()
    inp.max_jerk = (ACCELERATION_SHARE * np.array(limits.max_jerk_mps3)).tolist()
    inp.synchronization = Synchronization.Phase
    inp.current_position = np.asarray(start_m, dtype=np.float64).tolist()
    inp.current_velocity = inp.current_acceleration = [0.0, 0.0, 0.0]
    zero = np.zeros(3)
    dt_s = 1.0 / rate_hz
    segment = _join(otg, inp, np.asarray(end_m, dtype=np.float64), zero, zero, 0.0)
    if segment is None:
        raise UsageError("ruckig could not plan the approach to the path's start", _APPROACH_HINT)
    periods = max(int(np.ceil(segment.duration / dt_s - 1e-9)), 1)
    grid = np.arange(periods + 1, dtype=np.float64) * dt_s
    slow = segment.duration / (periods * dt_s)  # <= 1: velocity x slow, acceleration x slow^2
    states = [segment.at_time(min(t * slow, segment.duration)) for t in grid]
    position, velocity, acceleration = (np.array([state[k] for state in states]) for k in range(3))
    velocity *= slow
    acceleration *= slow**2
    position[-1], velocity[-1], acceleration[-1] = end_m, 0.0, 0.0
    return RetimedPath(
        dt_s=dt_s,
        t_s=grid,
        position_m=position,
        velocity_mps=velocity,
        acceleration_mps2=acceleration,
        profile_duration_s=float(segment.duration),
        drawn_duration_s=0.0,
    )


def _chain(
    points: FloatArray,
    velocity: FloatArray,
    acceleration: FloatArray,
    times: FloatArray,
    waypoints: list[int],
    limits: LimitsProfile,
) -> list[Trajectory]:
    """Ruckig segments between waypoint states, each from the exact end state of the last.

    Time-synchronised state-to-state problems have blocked duration intervals: joining the very next
    waypoint can take ruckig many times the profile's time. So each step tries the next few
    waypoints and takes the first that ruckig joins within ``STRETCH_ACCEPTED`` of the profile time
    (else the best of them).
    """
    otg = Ruckig(3)
    inp = InputParameter(3)
    inp.max_velocity = list(limits.max_velocity_mps)
    inp.max_acceleration = list(limits.max_acceleration_mps2)
    inp.max_jerk = list(limits.max_jerk_mps3)
    inp.current_position = points[0].tolist()
    inp.current_velocity = [0.0, 0.0, 0.0]
    inp.current_acceleration = [0.0, 0.0, 0.0]
    segments: list[Trajectory] = []
    at = 0
    last = len(waypoints) - 1
    while at < last:
        best: tuple[float, int, Trajectory] | None = None
        for ahead in range(at + 1, min(at + 1 + LOOKAHEAD_WAYPOINTS, last + 1)):
            index = waypoints[ahead]
            profile_s = float(times[index] - times[waypoints[at]])
            trajectory = _join(otg, inp, points[index], velocity[index], acceleration[index], profile_s)
            if trajectory is None:
                continue
            stretch = trajectory.duration / max(profile_s, 1e-9)
            if best is None or stretch < best[0]:
                best = (stretch, ahead, trajectory)
            if stretch <= STRETCH_ACCEPTED:
                break
        if best is None:
            raise UsageError(f"ruckig could not join waypoint {waypoints[at + 1]} of the path", _LIMITS_HINT)
        _, at, trajectory = best
        segments.append(trajectory)
        index = waypoints[at]
        inp.current_position = points[index].tolist()
        inp.current_velocity = velocity[index].tolist()
        inp.current_acceleration = acceleration[index].tolist()
    return segments


def _join(
    otg: Ruckig, inp: InputParameter, position: FloatArray, velocity: FloatArray, acceleration: FloatArray, min_s: float
) -> Trajectory | None:
    """The ruckig segment from ``inp``'s current state to the given state, lasting at least ``min_s``."""
    inp.target_position = position.tolist()
    inp.target_velocity = velocity.tolist()
    inp.target_acceleration = acceleration.tolist()
    inp.minimum_duration = min_s
    trajectory = Trajectory(3)
    return trajectory if _calculate(otg, inp, trajectory) else None


def _calculate(otg: Ruckig, inp: InputParameter, trajectory: Trajectory) -> bool:
    """One offline ruckig calculation; False when ruckig rejects the input or fails."""
    try:
        result = otg.calculate(inp, trajectory)
    except (RuckigError, ValueError, RuntimeError):  # ValueError: a result code the binding does not know (-101)
        return False
    return result in (Result.Working, Result.Finished)
