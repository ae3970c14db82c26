"""Retimed plans are within the limits, on the path, at the drawn speed where it fits, rest to rest."""

from __future__ import annotations

import numpy as np
import pytest
from planning_paths import circle_from, distance_to_polyline, shape

from controller.messages import FlightPlan, FloatArray, Trajectory
from controller.planning.planner import make_plan
from controller.planning.volume import PlanRefused, fit_into_volume, hover_point, outside_box, wall_margin_m
from controller.profile import ControlProfile, Profile
from controller.sim.synthetic_hand import SHAPES


@pytest.mark.parametrize("name", SHAPES)
def test_that_every_plan_is_within_the_limits_inside_the_box_and_rest_to_rest(name: str) -> None:
    profile = Profile()
    plan = make_plan(shape(name), profile)
    limits = profile.limits
    assert np.all(np.abs(plan.velocity_mps).max(axis=0) <= np.array(limits.max_velocity_mps) + 1e-6)
    assert np.all(np.abs(plan.acceleration_mps2).max(axis=0) <= np.array(limits.max_acceleration_mps2) + 1e-6)
    jerk = np.abs(np.diff(plan.acceleration_mps2, axis=0) / plan.dt_s).max(axis=0)
    assert np.all(jerk <= np.array(limits.max_jerk_mps3) * 1.01)
    assert not outside_box(plan.position_m, profile.flight_volume).any()
    assert np.allclose(np.diff(plan.t_s), 1.0 / profile.control.rate_hz)
    assert np.allclose(plan.position_m[0], [0.0, 0.0, profile.flight_volume.takeoff_height_m])
    assert np.allclose(plan.velocity_mps[[0, -1]], 0.0, atol=1e-9)


@pytest.mark.parametrize("name", SHAPES)
def test_that_the_plan_stays_on_the_approach_and_the_fitted_path(name: str) -> None:
    profile = Profile()
    trajectory = shape(name)
    plan = make_plan(trajectory, profile)
    volume = profile.flight_volume
    fitted = _fitted_path_m(trajectory, plan, profile)
    corners = np.concatenate([hover_point(volume)[None, :], fitted])  # the straight approach, then the path
    assert distance_to_polyline(plan.position_m, corners).max() < 0.02


def test_that_keep_speed_keeps_the_drawn_timing_when_it_fits_the_limits() -> None:
    base = Profile()  # 0.9 m: it fits from the hover point under the ceiling less its wall margin, no approach
    profile = base.model_copy(update={"flight_volume": base.flight_volume.model_copy(update={"target_size_m": 0.9})})
    slow = circle_from(top=False, duration_s=20.0)  # 0.14 m/s once scaled: well within limits
    plan = make_plan(slow, profile)
    assert plan.duration_s == pytest.approx(slow.duration_s, rel=0.05)


def test_that_time_optimal_is_faster_than_keep_speed_on_a_slow_drawing() -> None:
    base = Profile()
    fast = base.model_copy(update={"control": ControlProfile(retiming="time-optimal")})
    slow = shape("figure8", duration_s=30.0)
    keep = make_plan(slow, base)
    optimal = make_plan(slow, fast)
    assert optimal.duration_s < 0.6 * keep.duration_s
    assert np.abs(optimal.velocity_mps).max() <= max(base.limits.max_velocity_mps) + 1e-6


def test_that_a_drawing_faster_than_the_limits_is_slowed_only_as_needed() -> None:
    profile = Profile()
    quick = shape("line", duration_s=1.0)  # 1 m in a second: twice the speed limit
    plan = make_plan(quick, profile)
    assert plan.duration_s > 1.5
    assert np.abs(plan.velocity_mps).max(axis=0).max() > 0.8 * max(profile.limits.max_velocity_mps)


def test_that_a_plan_swinging_off_the_drawn_path_under_a_low_jerk_limit_is_refused_naming_the_jerk_limit() -> None:
    """At max_jerk_mps3 0.5 (allowed; the excitation check off) ruckig's segments swung a star's plan up to 14 cm
    off the drawn path, unchecked, the notes silent (R2's F5). Now a plan further off than half the tracking margin
    is refused, naming the jerk limit. Test fails before: the plan was made."""
    profile = Profile()
    soft = profile.model_copy(update={"limits": profile.limits.model_copy(update={"max_jerk_mps3": (0.5,) * 3})})
    trajectory = shape("star")
    with pytest.raises(PlanRefused, match=r"strays [0-9.]+ cm from the drawn path") as refused:
        make_plan(trajectory, soft)
    assert "limits.max_jerk_mps3 [0.5, 0.5, 0.5]" in str(refused.value) and "max_jerk_mps3" in str(refused.value.hint)


@pytest.mark.parametrize("name", SHAPES)
def test_that_a_plan_says_how_far_it_strays_from_the_drawn_path(name: str) -> None:
    profile = Profile()
    trajectory = shape(name)
    plan = make_plan(trajectory, profile)
    fitted = _fitted_path_m(trajectory, plan, profile)
    path = plan.position_m[np.flatnonzero(np.linalg.norm(plan.position_m - fitted[0], axis=1) < 1e-9)[0] :]
    said = [note for note in plan.notes if "of the drawn path" in note]
    off_cm = float(said[0].split(" cm ")[0].removeprefix("within "))
    assert off_cm == pytest.approx(100 * distance_to_polyline(path, fitted).max(), abs=0.15), said
    assert "at most 5.0 cm" in said[0]


def _fitted_path_m(trajectory: Trajectory, plan: FlightPlan, profile: Profile) -> FloatArray:
    """The drawn path as the planner fitted it into the volume, at the plan's own scale (its shrinks included)."""
    volume, margin_m = profile.flight_volume, wall_margin_m(profile)
    shrink = plan.scale / fit_into_volume(trajectory.position_m, volume, margin_m=margin_m).scale
    return fit_into_volume(trajectory.position_m, volume, shrink, margin_m).position_m
