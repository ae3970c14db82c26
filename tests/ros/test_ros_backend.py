"""The ROS backend on a real roscore: against ros-sim in this process, and against a driver written here.

The hand-written driver publishes what a ROS Tello driver would (nav_msgs/Odometry with the twist in the
base frame, a status string) for a drone turned 90 degrees, so the frame conversions are checked on
messages this project's simulator did not make.
"""

from __future__ import annotations

import json
import math
import signal
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from command_json import last_json

from controller.backends.errors import BackendError, BackendResult
from controller.backends.ros import RosBackend
from controller.clock import MonotonicClock
from controller.messages import FlightPhase, VelocitySetpoint
from controller.profile import RosProfile, SimProfile
from controller.ros.sim_node import RosSimNode

pytestmark = pytest.mark.filterwarnings("ignore:notifyAll:DeprecationWarning")  # inside rospy

QUICK_SIM = SimProfile(takeoff_duration_s=0.5, land_duration_s=0.5, velocity_noise_mps=0.0, drift_mps=0.0)


def wait_for(condition: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    deadline_s = time.monotonic() + timeout_s
    while time.monotonic() < deadline_s:
        if condition():
            return True
        time.sleep(0.02)
    return condition()


@pytest.fixture
def rospy(ros_master: str) -> Any:
    from controller.backends.ros_runtime import init_node

    return init_node("handpilot_tests", 5.0)


@pytest.fixture
def simulated(rospy: Any, namespace: str) -> Iterator[tuple[RosBackend, RosSimNode]]:
    """ros-sim's node and a connected backend, both in this process, on the session's roscore."""
    node = RosSimNode(QUICK_SIM, RosProfile(), namespace, seed=3)
    node.start()
    backend = RosBackend(RosProfile(), namespace, MonotonicClock(), uri=f"ros:{namespace}", connect_timeout_s=10.0)
    backend.connect()
    yield backend, node
    backend.close()
    node.stop()


def test_that_the_backend_takes_off_flies_in_the_drone_frame_and_lands(
    simulated: tuple[RosBackend, RosSimNode],
) -> None:
    backend, node = simulated
    assert backend.phase is FlightPhase.LANDED
    backend.takeoff()
    assert backend.phase is FlightPhase.TAKING_OFF  # type: ignore[comparison-overlap]  # at once, before the status says so (moved by takeoff(); mypy keeps the narrowing)
    assert wait_for(lambda: backend.phase is FlightPhase.FLYING)
    assert backend.takeoff_refusal() is None
    start = backend.truth_position_m
    assert start is not None and start[2] == pytest.approx(QUICK_SIM.takeoff_height_m, abs=0.02)
    for _ in range(30):  # 1.5 s at 20 Hz: 0.2 m/s right, 0.1 m/s down
        backend.send_velocity(VelocitySetpoint(right_mps=0.2, up_mps=-0.1))
        time.sleep(0.05)
    telemetry = backend.telemetry()
    moved = backend.truth_position_m - start
    assert telemetry is not None and telemetry.phase is FlightPhase.FLYING
    # What the drone flies (gain x command), in the Tello's whole dm/s as its driver reports them.
    assert telemetry.velocity_mps[0] == pytest.approx(round(0.2 * QUICK_SIM.velocity_gain, 1))
    assert telemetry.velocity_mps[2] == pytest.approx(round(-0.1 * QUICK_SIM.velocity_gain, 1))
    assert moved[0] > 0.15 and abs(moved[1]) < 0.02 and moved[2] < -0.05
    assert telemetry.height_m == pytest.approx(float(backend.truth_position_m[2]), abs=0.03)
    assert telemetry.battery_pct <= QUICK_SIM.battery_pct
    assert node.counts["cmd_vel"] >= 25
    backend.land()
    assert backend.phase is FlightPhase.LANDING
    assert wait_for(lambda: backend.phase is FlightPhase.LANDED)
    assert node.summary()["final_phase"] == "landed"


def test_that_a_stopped_node_ages_the_telemetry(simulated: tuple[RosBackend, RosSimNode]) -> None:
    backend, node = simulated
    assert wait_for(lambda: backend.telemetry() is not None)
    node.stop()
    time.sleep(0.6)
    telemetry = backend.telemetry()
    assert telemetry is not None and time.monotonic() - telemetry.t_s > 0.45  # odom stopped: the guard's input


def test_that_a_land_on_a_silent_link_shows_landing_not_the_last_status(
    simulated: tuple[RosBackend, RosSimNode],
) -> None:
    """The robot's node gone mid-flight (the link dead), the failsafe lands: past the ack time the phase stays
    ``landing`` (was: the last status's ``flying``/``taking_off``, in the flight log, the view and the status line)."""
    backend, node = simulated
    backend.takeoff()
    assert wait_for(lambda: backend.phase is FlightPhase.FLYING)
    node.stop()  # no status from here on
    backend.land()
    time.sleep(backend.settings.command_ack_timeout_s + 0.5)  # past the ack time: not a speed asked, a bound passed
    telemetry = backend.telemetry()
    assert backend.phase is FlightPhase.LANDING
    assert telemetry is not None and telemetry.phase is FlightPhase.LANDING


def test_that_a_takeoff_the_drone_refuses_comes_back_as_landed_with_the_reason(rospy: Any, namespace: str) -> None:
    node = RosSimNode(QUICK_SIM.model_copy(update={"battery_pct": 5.0}), RosProfile(), namespace)
    node.start()
    backend = RosBackend(RosProfile(), namespace, MonotonicClock(), connect_timeout_s=10.0)
    try:
        backend.connect()
        assert backend.takeoff_refusal() is None  # never asked
        backend.takeoff()
        assert wait_for(lambda: backend.phase is FlightPhase.LANDED)
        refusal = backend.takeoff_refusal()  # the status's refusal: the daemon ends as "takeoff refused: battery low"
        assert refusal is not None and refusal.result is BackendResult.LOW_BATTERY
        assert "motor stop" in str(refusal) and "charge the battery" in str(refusal)
        assert backend.last_error is refusal
    finally:
        backend.close()
        node.stop()


def test_that_connect_names_every_topic_nobody_serves(rospy: Any, namespace: str) -> None:
    backend = RosBackend(RosProfile(), namespace, MonotonicClock(), connect_timeout_s=1.0)
    with pytest.raises(BackendError) as caught:
        backend.connect()
    assert caught.value.result is BackendResult.CONNECTION_FAILED
    text = str(caught.value)
    for topic in ("odom (no message)", "status (no message)", "cmd_vel (no subscriber)", "takeoff (no subscriber)"):
        assert f"/{namespace}/{topic}" in text
    assert "ros-sim" in text


class TurnedDriver:
    """A minimal ROS driver written from the message definitions: a drone hovering turned 90 degrees left."""

    def __init__(self, rospy: Any, namespace: str) -> None:
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Empty, String

        self.rospy = rospy
        self.odom = rospy.Publisher(f"/{namespace}/odom", Odometry, queue_size=5)
        self.status = rospy.Publisher(f"/{namespace}/status", String, queue_size=5)
        self.twists: list[Any] = []
        self.subscribers = [
            rospy.Subscriber(f"/{namespace}/cmd_vel", Twist, self.twists.append),
            rospy.Subscriber(f"/{namespace}/takeoff", Empty, lambda _: None),
            rospy.Subscriber(f"/{namespace}/land", Empty, lambda _: None),
        ]
        self.phase = "landed"  # a robot already flying is refused at connect
        self.status_text: str | None = None

    def publish(self) -> None:
        from nav_msgs.msg import Odometry
        from std_msgs.msg import String

        message = Odometry()
        message.header.frame_id, message.child_frame_id = "odom", "base_link"
        message.pose.pose.position.z = 1.2
        message.pose.pose.orientation.z = math.sin(math.pi / 4)  # yaw +90 degrees: facing the odom frame's +y (left)
        message.pose.pose.orientation.w = math.cos(math.pi / 4)
        message.twist.twist.linear.x = 0.3  # forward in the base frame = left in the odom frame
        self.odom.publish(message)
        status = {"phase": self.phase, "battery_pct": 61.0, "flight_time_s": 12.5}
        self.status.publish(String(data=self.status_text or json.dumps(status)))

    def close(self) -> None:
        for handle in [self.odom, self.status, *self.subscribers]:
            handle.unregister()


def test_that_a_foreign_drivers_odometry_and_cmd_vel_are_converted_between_frames(rospy: Any, namespace: str) -> None:
    driver = TurnedDriver(rospy, namespace)
    backend = RosBackend(RosProfile(), namespace, MonotonicClock(), connect_timeout_s=10.0)
    stop = False

    def keep_publishing() -> None:
        while not stop:
            driver.publish()
            time.sleep(0.05)

    import threading

    publisher = threading.Thread(target=keep_publishing, daemon=True)
    publisher.start()
    try:
        backend.connect()
        driver.phase = "flying"  # taken off (by its own remote: the conversions are what is checked here)
        assert wait_for(lambda: backend.phase is FlightPhase.FLYING)
        telemetry = backend.telemetry()
        assert telemetry is not None and telemetry.phase is FlightPhase.FLYING
        # Facing left (yaw 90 degrees counter-clockwise = -90 in handpilot's clockwise yaw), moving forward
        # in its body frame: that is leftwards in the drone frame (right = -0.3).
        assert telemetry.yaw_deg == pytest.approx(-90.0)
        assert np.allclose(telemetry.velocity_mps, (-0.3, 0.0, 0.0), atol=1e-9)
        assert telemetry.height_m == pytest.approx(1.2) and telemetry.battery_pct == 61.0
        assert telemetry.flight_time_s == 12.5
        # A drone-frame forward command, for a drone facing left, is to the right of its body: base y < 0.
        sent = backend.send_velocity(VelocitySetpoint(forward_mps=0.2034, yaw_rate_dps=30.0))
        assert wait_for(lambda: bool(driver.twists))
        twist = driver.twists[-1]
        # Rounded to the 1 cm/s a Tello flies, and reported back as sent, in the drone frame.
        assert (twist.linear.x, twist.linear.y, twist.linear.z) == pytest.approx((0.0, -0.2, 0.0), abs=1e-9)
        assert (sent.right_mps, sent.forward_mps, sent.up_mps) == pytest.approx((0.0, 0.2, 0.0), abs=1e-9)
        assert twist.angular.z == pytest.approx(-math.radians(30.0))  # clockwise is negative about z up
        driver.status_text = "not json {"
        bad_before = backend.counters["bad_status"]
        assert wait_for(lambda: backend.counters["bad_status"] > bad_before)
        assert backend.telemetry() is not None  # the last good status stands; its age shows the silence
    finally:
        stop = True
        publisher.join(timeout=2.0)
        backend._release()
        driver.close()


@pytest.mark.parametrize("stop", [signal.SIGHUP, signal.SIGQUIT, signal.SIGTERM], ids=lambda s: s.name)
def test_that_ros_sim_prints_its_summary_when_its_terminal_closes_or_it_is_stopped(
    ros_sim: Callable[..., Any], namespace: str, stop: signal.Signals
) -> None:
    """SIGHUP (the terminal closed) and SIGQUIT killed it as Python's default does: no summary."""
    code, out, err = ros_sim(namespace).stop(stop)
    assert code == 0, err
    assert last_json(out, err)["final_phase"] == "landed"


def test_that_ros_sim_started_by_nohup_outlives_a_hangup(ros_sim: Callable[..., Any], namespace: str) -> None:
    """It put its own SIGHUP handler over the one nohup ignores: ``kill -HUP`` ended it."""
    sim = ros_sim(namespace, nohup=True)
    sim.process.send_signal(signal.SIGHUP)
    time.sleep(1.0)  # a handler would have stopped it at once
    assert sim.process.poll() is None, sim.stop()
    code, out, err = sim.stop(signal.SIGTERM)
    assert code == 0, err
    assert last_json(out, err)["final_phase"] == "landed"


def test_that_an_emergency_nobody_hears_is_said_at_connect_and_lands_the_robot(
    rospy: Any, namespace: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A profile's emergency_topic that no driver serves (a typo): connect said nothing, and a double Ctrl-C's
    emergency went to nobody while the run said EMERGENCY STOP, and nothing else was sent."""
    node = RosSimNode(QUICK_SIM, RosProfile(), namespace)
    node.start()
    settings = RosProfile(emergency_topic="emergency_typo")
    backend = RosBackend(settings, namespace, MonotonicClock(), connect_timeout_s=10.0)
    try:
        backend.connect()
        warning = capsys.readouterr().err
        assert f"/{namespace}/emergency_typo" in warning and "lands instead" in warning
        backend.takeoff()
        assert wait_for(lambda: backend.phase is FlightPhase.FLYING)
        backend.send_velocity(VelocitySetpoint(right_mps=0.2))
        backend.emergency()
        assert wait_for(lambda: node.counts["land"] == 1)
        assert backend.last_error is not None and "emergency_typo" in str(backend.last_error)
        assert backend.emergency_landed_instead  # the run's summary says landed instead, not a motor stop
        assert wait_for(lambda: node.summary()["final_phase"] == "landed")
    finally:
        backend.close()
        node.stop()


def test_that_a_driver_serving_the_emergency_topic_gets_no_warning(
    simulated: tuple[RosBackend, RosSimNode], capsys: pytest.CaptureFixture[str]
) -> None:
    assert "emergency" not in capsys.readouterr().err


def test_that_a_robot_already_flying_is_landed_and_refused_at_connect(simulated: tuple[RosBackend, RosSimNode]) -> None:
    """A second run on a namespace whose robot another run flies: it connected, idled beside the flight and, at its
    own second OK, sent velocities to the other run's drone from a position it never knew (two controllers for
    2.5 s, until a guard saw the drone not following). Now it lands it (a drone found flying is never left in the
    air: the found_airborne guard's promise) and never flies it."""
    first, node = simulated
    first.takeoff()
    assert wait_for(lambda: first.phase is FlightPhase.FLYING)
    second = RosBackend(RosProfile(), first.namespace, MonotonicClock(), connect_timeout_s=10.0)
    with pytest.raises(BackendError) as caught:
        second.connect()
    assert caught.value.result is BackendResult.CONNECTION_FAILED
    assert "already flying" in str(caught.value) and "told it to land" in str(caught.value)
    assert second.phase is FlightPhase.DISCONNECTED and node.counts["takeoff"] == 1
    assert wait_for(lambda: node.counts["land"] == 1) and wait_for(lambda: first.phase is FlightPhase.LANDED)


def test_that_ros_sim_says_when_its_master_no_longer_knows_it(
    ros_sim: Callable[..., Any], namespace: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """roscore stopped (or restarted) under a running ros-sim: it went on silently, unreachable for any new
    controller, whose connect then told the user to start the ros-sim that was running."""
    from controller.ros.master_process import RosCore, free_tcp_port
    from controller.ros.sim_node import MASTER_CHECK_S

    port = free_tcp_port()
    monkeypatch.setenv("ROS_MASTER_URI", f"http://127.0.0.1:{port}")  # ros-sim's own master, stopped below
    core = RosCore(port)
    try:
        assert core.wait_online(30.0)
        sim = ros_sim(namespace)
    finally:
        core.stop()
    time.sleep(2 * MASTER_CHECK_S + 0.5)
    code, out, err = sim.stop()
    assert code == 0 and last_json(out, err)["final_phase"] == "landed"
    assert err.count(f"http://127.0.0.1:{port} no longer knows this ros-sim") == 1, err
    assert "restart ros-sim" in err
    # rospy's own warning, once per topic as a node leaves a master that is gone: said once, above
    assert "out of sync" not in err


def test_that_connect_s_hint_for_the_root_namespace_is_a_command_that_runs(rospy: Any) -> None:
    """``ros:`` (the root) hinted `handpilot ros-sim --namespace ` with nothing after it."""
    backend = RosBackend(
        RosProfile(odom_topic=f"odom_{time.monotonic_ns()}"), "", MonotonicClock(), connect_timeout_s=0.5
    )
    with pytest.raises(BackendError) as caught:
        backend.connect()
    assert "`handpilot ros-sim --namespace /`" in str(caught.value)
