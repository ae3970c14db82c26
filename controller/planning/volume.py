"""From the hand's camera frame into the flight volume: the axis map, the shape-keeping scale, the box check.

The profile's ``flight_volume.axis_map`` names, for drone right, forward and up, the camera axis
(optionally negated) that drives it. The default ``["-x", "-z", "-y"]`` makes the drone repeat the
motion as the user drew it from the user's own point of view, facing the camera: the user's right
(the camera's -x, the image is not mirrored) is the drone's right, a hand moving towards the camera
(-z) flies forward, and up (-y, the image y points down) is up.

One uniform scale keeps the drawn shape: the path's largest extent becomes ``target_size_m``. The
scaled path is then placed inside the box, shrunk on every wall by ``wall_margin_m`` (room for the
tracking error, ``margin_m``, plus the distance the geofence looks ahead at the plan's top speed, so a
planned flight never trips it), as near the hover point (0, 0, takeoff_height_m) as it fits: its first point stays at the hover point when the
whole path fits from there, and is moved the least distance per axis otherwise (the planner then
flies an approach to it). Only a path larger than the box on some axis is scaled down, or refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.errors import UsageError
from controller.messages import FloatArray
from controller.profile import FlightVolumeProfile, Profile, plan_wall_margin_m

MIN_FITTED_EXTENT_M = 0.05  # a path the box squeezes below this is refused, not flown as a dot


class PlanRefused(UsageError):
    """A plan that cannot be made safe; the message names the reason."""


def axis_matrix(axis_map: tuple[str, str, str]) -> FloatArray:
    """The 3x3 matrix M with drone = M @ camera for an axis map such as ("-x", "-z", "-y")."""
    matrix = np.zeros((3, 3))
    for row, name in enumerate(axis_map):
        matrix[row, "xyz".index(name.lstrip("-"))] = -1.0 if name.startswith("-") else 1.0
    return matrix


def camera_to_drone(position_m: FloatArray, axis_map: tuple[str, str, str]) -> FloatArray:
    """Camera-frame points (N, 3) re-expressed on the drone's axes (no scale, no offset)."""
    return np.asarray(position_m, dtype=np.float64) @ axis_matrix(axis_map).T


def wall_margin_m(profile: Profile) -> FloatArray:
    """How far (per axis: right, forward, up) a plan keeps from every wall (``profile.plan_wall_margin_m``)."""
    return np.asarray(plan_wall_margin_m(profile), dtype=np.float64)


def box_bounds(volume: FlightVolumeProfile, margin_m: float | FloatArray = 0.0) -> tuple[FloatArray, FloatArray]:
    """Low and high corners of the flight volume (up starts at the higher of up_m and min_altitude_m)."""
    low = np.array([volume.right_m[0], volume.forward_m[0], max(volume.up_m[0], volume.min_altitude_m)])
    high = np.array([volume.right_m[1], volume.forward_m[1], volume.up_m[1]])
    return low + margin_m, high - margin_m


def outside_box(position_m: FloatArray, volume: FlightVolumeProfile, margin_m: float | FloatArray = 0.0) -> np.ndarray:
    """A boolean per point (N,): True where the point lies outside the (shrunk) volume."""
    low, high = box_bounds(volume, margin_m)
    points = np.atleast_2d(position_m)
    return np.asarray(np.any((points < low - 1e-9) | (points > high + 1e-9), axis=1))


def describe_breach(position_m: FloatArray, volume: FlightVolumeProfile, margin_m: float | FloatArray = 0.0) -> str:
    """Which bound the points cross first and by how much, for a refusal message."""
    low, high = box_bounds(volume, margin_m)
    position_m = np.atleast_2d(position_m)  # one point or many
    names = ("right", "forward", "up")
    worst = ""
    worst_m = 0.0
    for axis, name in enumerate(names):
        below = float(low[axis] - position_m[:, axis].min())
        above = float(position_m[:, axis].max() - high[axis])
        if below > worst_m:
            worst, worst_m = f"{name} below {low[axis]:.2f} m", below
        if above > worst_m:
            worst, worst_m = f"{name} above {high[axis]:.2f} m", above
    return f"{worst} by {worst_m:.3f} m" if worst else "inside"


def describe_offset(offset_m: FloatArray) -> str:
    """A move in the drone frame in words ("0.62 m right, 0.05 m back"), the axes under 5 mm left out ("" if all)."""
    names = (("right", "left"), ("forward", "back"), ("up", "down"))
    moves = [f"{abs(d):.2f} m {pair[int(d < 0)]}" for d, pair in zip(offset_m, names, strict=False) if abs(d) >= 0.005]
    return ", ".join(moves)


def hover_point(volume: FlightVolumeProfile) -> FloatArray:
    """Where the drone hovers after takeoff, and where every plan starts: (0, 0, takeoff_height_m)."""
    return np.array([0.0, 0.0, volume.takeoff_height_m])


@dataclass(frozen=True, slots=True)
class FittedPath:
    """The drawn path in the drone frame, scaled and placed; ``scale`` is drone metres per hand metre."""

    position_m: FloatArray  # (N, 3)
    scale: float
    notes: tuple[str, ...]


def place_in_box(shape_m: FloatArray, volume: FlightVolumeProfile, margin_m: float | FloatArray) -> FloatArray:
    """Where the path's first point goes: the point nearest the hover point (per axis) that keeps
    ``shape_m`` (the path relative to its first point) inside the box less ``margin_m``.

    The path must fit (its extent at most the box's on every axis).
    """
    low, high = box_bounds(volume, margin_m)
    lowest = low - shape_m.min(axis=0)
    highest = high - shape_m.max(axis=0)
    return np.asarray(np.clip(hover_point(volume), lowest, np.maximum(highest, lowest)), dtype=np.float64)


def fit_into_volume(
    camera_position_m: FloatArray,
    volume: FlightVolumeProfile,
    shrink: float = 1.0,
    margin_m: float | FloatArray | None = None,
) -> FittedPath:
    """Axis-map, scale to ``target_size_m`` (then by ``shrink``), place inside the box, or refuse.

    A path that is larger than the box less ``margin_m`` (per wall; default ``volume.margin_m``, the
    planner passes ``wall_margin_m``) on some axis is scaled down until it fits (``on_violation:
    scale``) or refused (``refuse``); a smaller one keeps its target size.
    """
    margin = volume.margin_m if margin_m is None else margin_m
    drone = camera_to_drone(camera_position_m, volume.axis_map)
    relative = drone - drone[0]
    extent_m = np.ptp(relative, axis=0)
    largest_m = float(extent_m.max())
    if largest_m <= 1e-6:
        raise PlanRefused("the drawn path has no extent (all its points are the same)", "draw a larger path")
    low, high = box_bounds(volume, margin)
    hover = hover_point(volume)
    if np.any(hover < low) or np.any(hover > high):
        raise PlanRefused(
            "the hover point (0, 0, takeoff_height_m) is not inside the flight volume less its wall margin"
            f" ({describe_breach(hover, volume, margin)})",
            "widen flight_volume, lower flight_volume.margin_m or limits.max_velocity_mps, or move takeoff_height_m",
        )
    scale = volume.target_size_m / largest_m
    notes = [f"scaled x{scale:.3g} so the largest extent is {volume.target_size_m:g} m"]
    room_m = high - low
    fits_per_axis = np.where(extent_m > 1e-12, room_m / np.maximum(extent_m, 1e-12), np.inf)
    tightest = int(np.argmin(fits_per_axis))
    fits_scale = float(fits_per_axis[tightest])
    if fits_scale < scale * (1.0 - 1e-9):  # not for a path that exactly fills the box
        axis = ("right", "forward", "up")[tightest]
        too_big = (
            f"{axis} extent {extent_m[tightest] * scale:.3f} m > {room_m[tightest]:.3f} m, the box less its margin"
        )
        if volume.on_violation == "refuse":
            raise PlanRefused(
                f"the path at {volume.target_size_m:g} m does not fit the flight volume ({too_big})",
                "set flight_volume.on_violation: scale, lower target_size_m, or widen flight_volume",
            )
        notes.append(f"scaled down to x{fits_scale:.3g} to fit the flight volume ({too_big})")
        scale = fits_scale
    scale *= shrink
    if largest_m * scale < MIN_FITTED_EXTENT_M:
        raise PlanRefused(
            f"inside the flight volume the path would be only {100 * largest_m * scale:.1f} cm across",
            "widen the flight volume or raise flight_volume.target_size_m",
        )
    shape_m = relative * scale
    start_m = place_in_box(shape_m, volume, margin)
    return FittedPath(position_m=start_m + shape_m, scale=scale, notes=tuple(notes))
