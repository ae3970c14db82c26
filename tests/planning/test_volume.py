"""The axis map and the fit into the flight volume keep the drawn shape and never leave the box."""

from __future__ import annotations

import numpy as np
import pytest
from planning_paths import circle_from

from controller.messages import Trajectory, frozen_array
from controller.planning.identifier import identification_hop
from controller.planning.planner import make_plan, verify_plan
from controller.planning.volume import (
    PlanRefused,
    axis_matrix,
    box_bounds,
    camera_to_drone,
    fit_into_volume,
    outside_box,
    wall_margin_m,
)
from controller.profile import FlightVolumeProfile, Profile


def test_that_the_default_axis_map_repeats_the_motion_from_the_users_point_of_view() -> None:
    volume = FlightVolumeProfile()
    # camera frame: x right in the (unmirrored) image, y down, z away from the camera
    users_right = camera_to_drone(np.array([[-1.0, 0.0, 0.0]]), volume.axis_map)[0]
    towards_camera = camera_to_drone(np.array([[0.0, 0.0, -1.0]]), volume.axis_map)[0]
    up = camera_to_drone(np.array([[0.0, -1.0, 0.0]]), volume.axis_map)[0]
    assert np.allclose(users_right, [1, 0, 0]) and np.allclose(towards_camera, [0, 1, 0]) and np.allclose(up, [0, 0, 1])


def test_that_an_axis_map_is_a_signed_permutation() -> None:
    matrix = axis_matrix(("z", "-x", "y"))
    assert np.allclose(matrix @ matrix.T, np.eye(3))
    assert np.allclose(matrix @ [1.0, 2.0, 3.0], [3.0, -1.0, 2.0])


def _square(size_m: float) -> np.ndarray:
    corners = np.array([[0, 0, 0], [size_m, 0, 0], [size_m, -size_m, 0], [0, -size_m, 0], [0, 0, 0]], float)
    return np.asarray(corners + np.array([0.0, 0.0, 0.6]), dtype=np.float64)


def test_that_a_path_that_fits_from_the_hover_point_starts_there_and_keeps_its_shape() -> None:
    volume = FlightVolumeProfile(target_size_m=0.6)
    camera = _square(0.2)  # right then up in the image: drone left then up
    fitted = fit_into_volume(camera, volume)
    assert np.allclose(fitted.position_m[0], [0.0, 0.0, volume.takeoff_height_m])
    drone = camera_to_drone(camera, volume.axis_map)
    assert np.allclose(fitted.position_m - fitted.position_m[0], (drone - drone[0]) * fitted.scale)
    assert np.max(np.ptp(fitted.position_m, axis=0)) == pytest.approx(0.6)
    assert not outside_box(fitted.position_m, volume, volume.margin_m).any()


def test_that_a_path_too_big_for_the_box_keeps_its_size_elsewhere_but_not_here() -> None:
    downward = np.array([[0.0, 0.0, 0.6], [0.0, 0.5, 0.6]])  # straight down in the image
    fits = fit_into_volume(downward, FlightVolumeProfile(target_size_m=1.0))  # 1 m of the 1.3 m of up room
    assert np.ptp(fits.position_m[:, 2]) == pytest.approx(1.0)
    assert not any("scaled down" in note for note in fits.notes)
    volume = FlightVolumeProfile(target_size_m=1.5)  # more than the 1.3 m: scaled down to fill it
    fitted = fit_into_volume(downward, volume)
    low, high = box_bounds(volume, volume.margin_m)
    assert fitted.position_m[:, 2].min() == pytest.approx(low[2]) and fitted.position_m[:, 2].max() == pytest.approx(
        high[2]
    )
    assert any("scaled down" in note and "up extent 1.500 m > 1.300 m" in note for note in fitted.notes)


def test_that_a_path_too_big_for_the_box_is_refused_with_the_reason_when_asked() -> None:
    volume = FlightVolumeProfile(target_size_m=1.5, on_violation="refuse")
    downward = np.array([[0.0, 0.0, 0.6], [0.0, 0.5, 0.6]])
    with pytest.raises(PlanRefused, match=r"does not fit the flight volume \(up extent"):
        fit_into_volume(downward, volume)


def test_that_a_path_that_cannot_fit_from_the_hover_point_is_moved_the_least_distance() -> None:
    volume = FlightVolumeProfile()
    fitted = fit_into_volume(circle_from(top=True).position_m, volume)
    low, _ = box_bounds(volume, volume.margin_m)
    assert np.max(np.ptp(fitted.position_m, axis=0)) == pytest.approx(volume.target_size_m)  # the target size kept
    assert fitted.position_m[:, 2].min() == pytest.approx(low[2])  # lifted just enough: the bottom on the margin
    assert np.allclose(fitted.position_m[0, :2], 0.0)  # no sideways move: it fits there
    assert not outside_box(fitted.position_m, volume, volume.margin_m).any()


def test_that_a_path_without_extent_is_refused() -> None:
    with pytest.raises(PlanRefused, match="no extent"):
        fit_into_volume(np.zeros((5, 3)), FlightVolumeProfile())


def test_that_the_planner_refuses_a_drone_frame_trajectory() -> None:
    trajectory = Trajectory(frozen_array([0.0, 1.0]), frozen_array(_square(0.2)[:2]), frame="drone")
    with pytest.raises(PlanRefused, match="camera-frame"):
        make_plan(trajectory, Profile())


def test_that_a_plan_made_for_another_profile_is_refused_before_flight() -> None:
    plan = make_plan(_line_trajectory(), Profile())
    slower = Profile().model_copy(
        update={"limits": Profile().limits.model_copy(update={"max_velocity_mps": (0.1, 0.1, 0.1)})}
    )
    with pytest.raises(PlanRefused, match="velocity limit"):
        verify_plan(plan, slower)
    faster_loop = Profile().model_copy(update={"control": Profile().control.model_copy(update={"rate_hz": 50.0})})
    with pytest.raises(PlanRefused, match="rate_hz"):
        verify_plan(plan, faster_loop)
    higher = Profile().model_copy(
        update={"flight_volume": Profile().flight_volume.model_copy(update={"takeoff_height_m": 1.2})}
    )
    with pytest.raises(PlanRefused, match="hover point"):
        verify_plan(plan, higher)
    verify_plan(plan, Profile())  # the profile it was made for accepts it


def _line_trajectory() -> Trajectory:
    t_s = np.linspace(0.0, 3.0, 61)
    position = np.column_stack([-0.1 * t_s, -0.02 * t_s, 0.6 + 0.0 * t_s])
    return Trajectory(frozen_array(t_s), frozen_array(position))


def test_that_the_identification_hop_keeps_the_walls_margin_in_a_small_volume() -> None:
    """The hop before a plan flies out and back towards the volume's middle; a long hop in a narrow volume (both
    allowed) went past the wall itself (0.3 m out in a box 0.25 m either side), where the geofence lands the drone."""
    base = Profile()
    volume = base.flight_volume.model_copy(update={"right_m": (-0.25, 0.25), "forward_m": (-0.25, 0.25)})
    profile = base.model_copy(
        update={"flight_volume": volume, "control": base.control.model_copy(update={"identification_hop_m": 0.3})}
    )
    for start in ([0.0, 0.0, 0.8], [0.01, -0.012, 1.2], [-0.012, 0.0125, 1.0]):
        hop = identification_hop(np.array(start), profile)
        assert hop is not None
        position = np.asarray(hop.position_m)
        assert np.allclose(position[0], start) and np.allclose(position[-1], start)
        assert not outside_box(position, volume, wall_margin_m(profile) - 1e-6).any()
        assert np.ptp(position[:, 2]) >= 0.29  # the height's hop, with room, is flown whole
