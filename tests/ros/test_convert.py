"""handpilot's frames against REP 103: axes, signs and the base frame (no ROS needed)."""

from __future__ import annotations

import math

import pytest

from controller.backends import ros_convert as convert
from controller.backends.errors import BackendError
from controller.backends.ros import parse_namespace, status_sample
from controller.backends.ros_runtime import resolve
from controller.messages import FlightPhase, VelocitySetpoint
from controller.profile import RosProfile


def test_that_the_drone_frame_maps_to_x_forward_y_left_z_up() -> None:
    assert convert.drone_to_rep103((1.0, 0.0, 0.0)) == (0.0, -1.0, 0.0)  # right is -y
    assert convert.drone_to_rep103((0.0, 1.0, 0.0)) == (1.0, 0.0, 0.0)  # forward is +x
    assert convert.drone_to_rep103((0.0, 0.0, 1.0)) == (0.0, 0.0, 1.0)  # up is +z
    assert convert.rep103_to_drone(convert.drone_to_rep103((0.3, -0.2, 0.1))) == pytest.approx((0.3, -0.2, 0.1))


def test_that_clockwise_yaw_is_negative_about_z_and_nose_up_is_negative_pitch() -> None:
    x, y, z, w = convert.attitude_to_quaternion(90.0)  # turned clockwise (to the right) by 90 degrees
    assert (x, y, z, w) == pytest.approx((0.0, 0.0, -math.sin(math.pi / 4), math.cos(math.pi / 4)))
    _, qy, _, _ = convert.attitude_to_quaternion(0.0, pitch_deg=10.0)  # nose up
    assert qy < 0  # REP 103: positive pitch about y (left) puts the nose down
    qx, _, _, _ = convert.attitude_to_quaternion(0.0, roll_deg=10.0)  # right side down
    assert qx > 0
    for attitude in [(30.0, 5.0, -7.0), (-170.0, -20.0, 15.0), (0.0, 0.0, 0.0)]:
        assert convert.quaternion_to_attitude(convert.attitude_to_quaternion(*attitude)) == pytest.approx(attitude)


def test_that_a_setpoint_goes_out_in_the_base_frame_and_comes_back() -> None:
    setpoint = VelocitySetpoint(right_mps=0.1, forward_mps=0.2, up_mps=-0.05, yaw_rate_dps=20.0)
    linear, yaw_rate_rps = convert.setpoint_to_twist(setpoint)
    assert linear == pytest.approx((0.2, -0.1, -0.05)) and yaw_rate_rps == pytest.approx(-math.radians(20.0))
    # Turned right by 90 degrees, the drone frame's forward is the body's left.
    assert convert.setpoint_to_twist(VelocitySetpoint(forward_mps=0.2), yaw_deg=90.0)[0] == pytest.approx(
        (0.0, 0.2, 0.0), abs=1e-12
    )
    back = convert.twist_to_setpoint(*convert.setpoint_to_twist(setpoint, 37.0), yaw_deg=37.0)
    assert (back.right_mps, back.forward_mps, back.up_mps, back.yaw_rate_dps) == pytest.approx((0.1, 0.2, -0.05, 20.0))
    nan = convert.setpoint_to_twist(VelocitySetpoint(right_mps=math.nan, forward_mps=math.inf))
    assert nan == ((0.0, 0.0, 0.0), 0.0)  # a non-finite command holds, as the Tello backend's does


def test_that_namespaces_and_topics_resolve_as_ros_names() -> None:
    settings = RosProfile()
    assert parse_namespace("ros", settings) == "tello"
    assert parse_namespace("ros:drone1", settings) == "drone1"
    assert resolve("tello", "cmd_vel") == "/tello/cmd_vel"
    assert resolve("/", "cmd_vel") == "/cmd_vel" and resolve("", "odom") == "/odom"
    assert resolve("a/b/", "ground_truth/state") == "/a/b/ground_truth/state"
    assert resolve("tello", "/global/odom") == "/global/odom"
    for bad in ("ros:9lives", "ros:has space", "ros:a-b", "rosx", "ros:a//b"):  # a//b: rospy's warnings, then on
        with pytest.raises(BackendError) as caught:
            parse_namespace(bad, settings)
        assert caught.value.exit_code == 2


def test_that_the_status_names_what_is_wrong() -> None:
    sample = status_sample('{"phase":"flying","battery_pct":55,"flight_time_s":3.5}', 10.0)
    assert sample.phase is FlightPhase.FLYING and sample.battery_pct == 55.0 and sample.received_s == 10.0
    for text, problem in [
        ('{"battery_pct": 50}', "phase"),
        ('{"phase": "flying"}', "battery_pct"),
        ('{"phase": "hovering", "battery_pct": 50}', "hovering"),
        ("[1, 2]", "JSON object"),
        ('{"phase": "flying", "battery_pct": NaN}', "non-finite"),
    ]:
        with pytest.raises(ValueError, match=problem):
            status_sample(text, 0.0)


def test_that_ros_sim_says_a_bad_namespace_of_its_namespace_option(capsys: pytest.CaptureFixture[str]) -> None:
    """It was "bad backend URI: ..." with the hint of `run --backend ros:NAMESPACE`, an option ros-sim has not."""
    from controller.cli import main

    assert main(["ros-sim", "--namespace", "a//b"]) == 2
    err = capsys.readouterr().err
    assert "--namespace 'a//b' is not a ROS namespace" in err and "backend URI" not in err, err
    assert "joined by single slashes" in err
