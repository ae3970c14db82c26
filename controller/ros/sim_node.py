"""``handpilot ros-sim``: the simulator's Tello physics as a ROS 1 node behind a Tello driver's topics.

It does what a ROS Tello driver does with a real drone: ``cmd_vel`` (geometry_msgs/Twist, base frame,
m/s) becomes the Tello's body-frame rc in device units (integer cm/s, clamped to 100), ``takeoff``,
``land`` and ``emergency`` (std_msgs/Empty) become the SDK commands, and the drone's state, at its
telemetry rate, becomes ``odom`` (nav_msgs/Odometry: the reported velocity and height, the position
dead-reckoned from that velocity, as a Tello's own estimate would) and ``status`` (std_msgs/String,
one JSON object). ``ground_truth/state`` (nav_msgs/Odometry, ``ground_truth_rate_hz``) is the
physics' true pose, for evaluation, as Gazebo-style simulators publish it. The physics is
controller/sim/tello_physics.py, the same model the ``sim`` backend flies, on this process's clock; each
controller that connects while the drone is on the ground gets a fresh one, as each ``sim`` run does.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import threading
from collections.abc import Callable
from typing import Any

from controller.backends import ros_convert as convert
from controller.backends.ros_runtime import init_node, master_uri, resolve
from controller.backends.tello_units import rc_from_setpoint, telemetry_from_state
from controller.clock import Clock, MonotonicClock
from controller.messages import FlightPhase, Telemetry, as_vector3
from controller.profile import RosProfile, SimProfile
from controller.sim.tello_physics import TelloPhysics

MASTER_CHECK_S = 2.0  # how often ros-sim asks its master whether it still knows it


def _next_instant(previous_s: float, period_s: float, now_s: float) -> float:
    """The grid instant after ``previous_s``; instants already past are skipped, not published in a burst."""
    following_s = previous_s + period_s
    if following_s < now_s:
        following_s = (math.floor(now_s / period_s) + 1) * period_s
    return following_s


def node_name(namespace: str) -> str:
    """One simulator per namespace: a second one with the same name replaces the first (ROS's rule)."""
    slug = "_".join(part for part in namespace.split("/") if part)
    return f"{slug or 'root'}_sim"


def status_json(phase: FlightPhase, battery_pct: float, flight_time_s: float, refusals: int, refusal: str) -> str:
    """The status topic's one JSON object (docs/ros.md)."""
    return json.dumps(
        {
            "phase": phase.value,
            "battery_pct": battery_pct,
            "flight_time_s": flight_time_s,
            "refusals": refusals,
            "refusal": refusal,
        },
        separators=(",", ":"),
    )


class RosSimNode:
    """TelloPhysics behind ROS topics; ``start()`` joins the graph, ``stop()`` leaves it."""

    def __init__(
        self,
        sim: SimProfile,
        ros: RosProfile,
        namespace: str,
        *,
        seed: int | None = None,
        clock: Clock | None = None,
    ) -> None:
        self.sim = sim
        self.ros = ros
        self.namespace = namespace
        self.clock = clock or MonotonicClock()
        self.seed = seed
        self.physics = TelloPhysics(sim, seed=seed)
        self.sessions = 0  # controllers that got a fresh drone
        self._controllers = 0  # publishers on takeoff seen last
        self._lock = threading.Lock()
        self._start_s = self.clock.now_s()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._publishers: dict[str, Any] = {}
        self._subscribers: list[Any] = []
        self._rospy: Any = None
        self._odom_xy_m = [0.0, 0.0]  # the dead-reckoned position: right, forward
        self._last_sample: tuple[float, float] | None = None  # (t_s, yaw_deg) of the last odom
        self.refusals = 0
        self.refusal = ""
        self.counts = {"cmd_vel": 0, "takeoff": 0, "land": 0, "emergency": 0, "odom": 0, "ground_truth": 0}

    def topic(self, name: str) -> str:
        return resolve(self.namespace, name)

    def _t(self) -> float:
        return self.clock.now_s() - self._start_s

    # --- lifecycle ----------------------------------------------------------------------------------

    def start(self) -> None:
        rospy = init_node(node_name(self.namespace), self.ros.master_timeout_s, anonymous=False)
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Empty, String

        self._rospy = rospy
        r = self.ros
        self._publishers = {
            "odom": rospy.Publisher(self.topic(r.odom_topic), Odometry, queue_size=5, tcp_nodelay=True),
            "status": rospy.Publisher(self.topic(r.status_topic), String, queue_size=5, tcp_nodelay=True),
        }
        if r.ground_truth_topic:
            self._publishers["ground_truth"] = rospy.Publisher(
                self.topic(r.ground_truth_topic), Odometry, queue_size=5, tcp_nodelay=True
            )
        self._messages = (Odometry, String)
        self._subscribers = [
            rospy.Subscriber(self.topic(r.cmd_vel_topic), Twist, self._on_cmd_vel, queue_size=5, tcp_nodelay=True),
            rospy.Subscriber(self.topic(r.takeoff_topic), Empty, self._command(self._takeoff), tcp_nodelay=True),
            rospy.Subscriber(self.topic(r.land_topic), Empty, self._command(self._land), tcp_nodelay=True),
            rospy.Subscriber(self.topic(r.emergency_topic), Empty, self._command(self._emergency), tcp_nodelay=True),
        ]
        with self._lock:
            self._start_s = self.clock.now_s()
            self.physics.note_command(0.0)
        self._thread = threading.Thread(target=self._publish_loop, name="ros-sim-state", daemon=True)
        self._thread.start()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until stopped (or ROS shuts this node down); True if it stopped."""
        deadline_s = None if timeout_s is None else self.clock.now_s() + timeout_s
        while not self._stop.is_set():
            if self._rospy is not None and self._rospy.is_shutdown():
                self._stop.set()
                break
            if deadline_s is not None and self.clock.now_s() >= deadline_s:
                return False
            self._stop.wait(0.1)
        return True

    def request_stop(self) -> None:
        """Ask the node to stop (safe from a signal handler); ``wait`` then returns."""
        self._stop.set()

    def stop(self) -> None:
        """Stop publishing and leave the graph."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for handle in [*self._subscribers, *self._publishers.values()]:
            with contextlib.suppress(Exception):  # a graph already shut down has nothing left to unregister
                handle.unregister()
        self._subscribers, self._publishers = [], {}

    def summary(self) -> dict[str, Any]:
        with self._lock:
            position = [round(float(v), 4) for v in self.physics.position_m]
            return {
                "namespace": resolve(self.namespace, ""),
                "sessions": self.sessions,
                "received": dict(self.counts),
                "refusals": self.refusals,
                "events": [f"{t:.2f} s: {what}" for t, what in self.physics.events],
                "final_phase": self.physics.phase.value,
                "final_position_m": position,
                "battery_pct": round(self.physics.battery_pct, 2),
            }

    # --- commands in ----------------------------------------------------------------------------------

    def _command(self, action: Callable[[float], str | None]) -> Callable[[Any], None]:
        def handle(_message: Any) -> None:
            with self._lock:
                refusal = action(self._t())
                if refusal:
                    self.refusals += 1
                    self.refusal = refusal

        return handle

    def _takeoff(self, t_s: float) -> str | None:
        self.counts["takeoff"] += 1
        refusal = self.physics.takeoff(t_s)
        if refusal is None:
            self._odom_xy_m = [0.0, 0.0]
        return None if refusal is None else f"takeoff: {refusal}"

    def _land(self, t_s: float) -> str | None:
        self.counts["land"] += 1
        refusal = self.physics.land(t_s)
        return None if refusal is None else f"land: {refusal}"

    def _emergency(self, t_s: float) -> str | None:
        self.counts["emergency"] += 1
        self.physics.emergency(t_s)
        return None

    def _on_cmd_vel(self, twist: Any) -> None:
        # A Tello's rc is in its body frame, as cmd_vel is in the base frame: axes and signs only, no turn.
        linear = (float(twist.linear.x), float(twist.linear.y), float(twist.linear.z))
        setpoint = convert.twist_to_setpoint(linear, float(twist.angular.z), 0.0)
        with self._lock:
            self.counts["cmd_vel"] += 1
            self.physics.rc(self._t(), *rc_from_setpoint(setpoint))

    # --- state out ------------------------------------------------------------------------------------

    def _publish_loop(self) -> None:
        """The drone's state every 1/telemetry_rate_hz, the ground truth every 1/ground_truth_rate_hz.

        Between those instants it watches for a new controller (see ``_fresh_drone_for_a_new_controller``).
        """
        telemetry_period_s = 1.0 / self.sim.telemetry_rate_hz
        truth_period_s = 1.0 / self.ros.ground_truth_rate_hz if "ground_truth" in self._publishers else math.inf
        first_truth_s = 0.0 if math.isfinite(truth_period_s) else math.inf
        next_telemetry_s, next_truth_s = 0.0, first_truth_s
        while not self._stop.is_set():
            if self._fresh_drone_for_a_new_controller():
                next_telemetry_s, next_truth_s = 0.0, first_truth_s
            due_s = min(next_telemetry_s, next_truth_s)
            if self._stop.wait(max(self._start_s + due_s - self.clock.now_s(), 0.0)):
                return
            if next_telemetry_s <= due_s:
                self._publish_state(next_telemetry_s)
                next_telemetry_s = _next_instant(next_telemetry_s, telemetry_period_s, self._t())
            if next_truth_s <= due_s:
                self._publish_truth()
                next_truth_s = _next_instant(next_truth_s, truth_period_s, self._t())

    def _fresh_drone_for_a_new_controller(self) -> bool:
        """A controller that connects while the drone is on the ground gets a fresh one, as each
        ``--backend sim`` run does: time 0, the profile's battery, the seed's noise and drift from their
        start. A controller is a publisher on ``takeoff``; True when the physics was made anew.
        """
        controllers = self._subscribers[1].get_num_connections() if len(self._subscribers) > 1 else 0
        arrived = controllers > self._controllers
        self._controllers = controllers
        with self._lock:
            if not arrived or self.physics.phase is not FlightPhase.LANDED:
                return False
            self.physics = TelloPhysics(self.sim, seed=self.seed)
            self._start_s = self.clock.now_s()
            self.physics.note_command(0.0)
            self._odom_xy_m = [0.0, 0.0]
            self._last_sample = None
            self.sessions += 1
        return True

    def _publish_state(self, sample_s: float) -> None:
        with self._lock:
            fields = self.physics.state_fields(sample_s)
            telemetry = telemetry_from_state(sample_s, self.physics.phase, fields)
            yaw_rate_dps = self._integrate_odom(telemetry)
            odom = self._odometry(
                (self._odom_xy_m[0], self._odom_xy_m[1], telemetry.height_m),
                telemetry.velocity_mps,
                (telemetry.yaw_deg, telemetry.pitch_deg, telemetry.roll_deg),
                yaw_rate_dps,
            )
            status = status_json(
                telemetry.phase, telemetry.battery_pct, telemetry.flight_time_s, self.refusals, self.refusal
            )
            self.counts["odom"] += 1
        self._publish("odom", odom)
        self._publish("status", self._messages[1](data=status))

    def _integrate_odom(self, telemetry: Telemetry) -> float:
        """Dead-reckon the horizontal position from the reported velocity; returns the yaw rate seen."""
        previous, self._last_sample = self._last_sample, (telemetry.t_s, telemetry.yaw_deg)
        if previous is None:
            return 0.0
        dt_s = telemetry.t_s - previous[0]
        if dt_s <= 0:
            return 0.0
        self._odom_xy_m[0] += telemetry.velocity_mps[0] * dt_s
        self._odom_xy_m[1] += telemetry.velocity_mps[1] * dt_s
        return (telemetry.yaw_deg - previous[1]) / dt_s

    def _publish_truth(self) -> None:
        with self._lock:
            self.physics.advance(self._t())
            position = as_vector3(self.physics.position_m)
            velocity = as_vector3(self.physics.velocity_mps)
            message = self._odometry(position, velocity, (self.physics.yaw_deg, 0.0, 0.0), 0.0)
            self.counts["ground_truth"] += 1
        self._publish("ground_truth", message)

    def _odometry(
        self,
        position_m: tuple[float, float, float],
        velocity_mps: tuple[float, float, float],
        attitude_deg: tuple[float, float, float],
        yaw_rate_dps: float,
    ) -> Any:
        """nav_msgs/Odometry: pose in the odom frame, twist in the base frame (REP 103, nav_msgs' rule)."""
        message = self._messages[0]()
        message.header.stamp = self._rospy.Time.now()
        message.header.frame_id = self.ros.odom_frame
        message.child_frame_id = self.ros.base_frame
        p = message.pose.pose.position
        p.x, p.y, p.z = convert.drone_to_rep103(position_m)
        q = message.pose.pose.orientation
        q.x, q.y, q.z, q.w = convert.attitude_to_quaternion(*attitude_deg)
        base = convert.rotate_z(convert.drone_to_rep103(velocity_mps), math.radians(attitude_deg[0]))
        v = message.twist.twist.linear
        v.x, v.y, v.z = base
        message.twist.twist.angular.z = -math.radians(yaw_rate_dps)
        return message

    def _publish(self, key: str, message: Any) -> None:
        publisher = self._publishers.get(key)
        if publisher is None:
            return
        with contextlib.suppress(Exception):  # the graph is shutting down: the loop ends with it
            publisher.publish(message)


def serve(
    sim: SimProfile,
    ros: RosProfile,
    namespace: str,
    *,
    seed: int | None = None,
    duration_s: float | None = None,
    on_ready: Callable[[RosSimNode], None] | None = None,
) -> dict[str, Any]:
    """Run the node until ``duration_s`` passes, a stop signal, or ROS replaces it; returns its summary.

    SIGINT, SIGTERM, SIGHUP and SIGQUIT stop it (SIGHUP, its terminal closed, and SIGQUIT killed it as Python's
    default does, with no summary); one it was started ignoring (``nohup``: SIGHUP) stays ignored."""
    import signal

    node = RosSimNode(sim, ros, namespace, seed=seed)
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
            if signal.getsignal(sig) is not signal.SIG_IGN:  # one it was started ignoring (``nohup``) stays so
                signal.signal(sig, lambda *_: node.request_stop())
    node.start()
    watcher = threading.Thread(target=_watch_master, args=(node,), name="ros-sim-master", daemon=True)
    watcher.start()
    try:
        if on_ready is not None:
            on_ready(node)
        node.wait(duration_s)
    finally:
        node.stop()
    return node.summary()


def _watch_master(node: RosSimNode) -> None:
    """Say once on standard error when the master no longer knows this node (it stopped, or restarted and lost the
    registrations): no new controller can find it then, though a flight under way goes on (its connections are
    its own). On a thread of its own: a master gone from the network may hold a call for minutes."""
    import rosgraph
    import rospy

    name = rospy.get_name()
    said = False
    while not node.wait(MASTER_CHECK_S):
        try:
            rosgraph.Master(name).lookupNode(name)
            known = True
        except Exception:  # refused, unknown node, a broken reply: not known either way
            known = False
        if not known and not said:
            with contextlib.suppress(OSError):
                print(
                    f"ros-sim: the ROS master at {master_uri()} no longer knows this ros-sim (it stopped or restarted): "
                    f"no new controller can find {resolve(node.namespace, '')} (a flight under way goes on); "
                    "restart ros-sim once a master runs",
                    file=sys.stderr,
                    flush=True,
                )
        said = said or not known
