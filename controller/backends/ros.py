"""The ROS 1 backend: a robot behind the topics of the common ROS 1 Tello drivers, on a real ROS master.

``ros`` uses the profile's ``backend.ros.namespace`` (default ``tello``: ``/tello/cmd_vel``, ...),
``ros:NAMESPACE`` another one, ``ros:/`` the root. It publishes ``cmd_vel`` (geometry_msgs/Twist: m/s
and rad/s in the base frame, REP 103) every control tick while flying, and ``takeoff``, ``land``,
``emergency`` (std_msgs/Empty). It listens to ``odom`` (nav_msgs/Odometry: the robot's own estimate;
velocity and height become the Telemetry, stamped on receipt on the injected clock, so a silent node
ages the telemetry and trips the link guard), ``status`` (std_msgs/String holding one JSON object:
phase, battery_pct, flight_time_s, refusals, refusal) and, from a simulator, ``ground_truth/state``
(evaluation only, like the simulator backend's truth). Frames change here and only here
(controller/backends/ros_convert.py). docs/ros.md has the topics, the frames and the status fields.

Like the Tello backend it never blocks the loop: takeoff and land publish and return; the phase they
start holds until the status shows the robot doing it, or for ``command_ack_timeout_s``.
"""

from __future__ import annotations

import contextlib
import json
import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.backends import ros_convert as convert
from controller.backends.base import Backend
from controller.backends.errors import BackendError, BackendResult
from controller.backends.ros_runtime import init_node, resolve
from controller.clock import Clock
from controller.errors import warn_on_stderr
from controller.messages import FlightPhase, FloatArray, Telemetry, VelocitySetpoint
from controller.profile import Profile, RosProfile

NODE_NAME = "handpilot"
CLOSE_WAIT_S = 12.0  # close(): how long to wait for a landing the status reports
EMERGENCY_GRACE_S = 1.0  # connect(): how long after the other topics to wait for a subscriber on emergency
TRUTH_MAX_AGE_S = 0.5  # a ground truth older than this is not extrapolated to now
_AIRBORNE = (FlightPhase.TAKING_OFF, FlightPhase.FLYING, FlightPhase.LANDING)
_ACKNOWLEDGED_BY = {
    FlightPhase.TAKING_OFF: (FlightPhase.TAKING_OFF, FlightPhase.FLYING, FlightPhase.LANDING),
    FlightPhase.LANDING: (FlightPhase.LANDING, FlightPhase.LANDED),
    FlightPhase.EMERGENCY: (FlightPhase.EMERGENCY, FlightPhase.LANDED),
}
_URI_HINT = "use ros (the profile's backend.ros.namespace), ros:NAMESPACE such as ros:tello or ros:/drone1, or ros:/"


@dataclass(frozen=True, slots=True)
class OdomSample:
    """One odometry message in handpilot's frame, stamped when it arrived."""

    received_s: float
    position_m: tuple[float, float, float]  # right, forward, up (the robot's own estimate)
    velocity_mps: tuple[float, float, float]  # right, forward, up, in the odom (drone) frame
    attitude_deg: tuple[float, float, float]  # yaw (clockwise), pitch (nose up), roll (right down)


@dataclass(frozen=True, slots=True)
class StatusSample:
    """One status message, stamped when it arrived."""

    received_s: float
    phase: FlightPhase
    battery_pct: float
    flight_time_s: float
    refusals: int = 0
    refusal: str = ""


def parse_namespace(uri: str, settings: RosProfile) -> str:
    """``ros`` -> the profile's namespace; ``ros:NAME`` -> ``NAME``; BackendError(BAD_URI) for anything else."""
    scheme, sep, rest = uri.strip().partition(":")
    if scheme.lower() != "ros":
        raise BackendError(BackendResult.BAD_URI, "parse_namespace()", f"{uri!r} is not a ros URI", _URI_HINT)
    namespace = rest if sep else settings.namespace
    probe = resolve(namespace, "x")
    parts = [p for p in probe.split("/") if p]
    if (
        "//" in probe  # an empty name between two slashes: rospy warns of an illegal graph name, and goes on
        or not all(p[0].isalpha() or p[0] == "_" for p in parts)
        or not all(c.isalnum() or c == "_" for p in parts for c in p)
    ):
        raise BackendError(
            BackendResult.BAD_URI, "parse_namespace()", f"{namespace!r} is not a ROS namespace", _URI_HINT
        )
    return namespace


def odom_sample(message: Any, received_s: float) -> OdomSample:
    """nav_msgs/Odometry (odom frame, twist in the base frame) -> handpilot's frame."""
    p, q = message.pose.pose.position, message.pose.pose.orientation
    attitude = convert.quaternion_to_attitude((q.x, q.y, q.z, q.w))
    linear = message.twist.twist.linear
    # REP 103 / nav_msgs: the twist is in the child (base) frame; turn it into the odom frame by the yaw.
    odom_velocity = convert.rotate_z((linear.x, linear.y, linear.z), -math.radians(attitude[0]))
    return OdomSample(
        received_s=received_s,
        position_m=convert.rep103_to_drone((p.x, p.y, p.z)),
        velocity_mps=convert.rep103_to_drone(odom_velocity),
        attitude_deg=attitude,
    )


def status_sample(text: str, received_s: float) -> StatusSample:
    """The status JSON -> a StatusSample; ValueError naming the problem for anything else."""
    data = json.loads(text)
    if not isinstance(data, dict):
        raise ValueError("the status is not a JSON object")
    try:
        phase = FlightPhase(data["phase"])
        battery_pct = float(data["battery_pct"])
    except KeyError as exc:
        raise ValueError(f"the status has no {exc.args[0]!r}") from None
    flight_time_s = float(data.get("flight_time_s", 0.0))
    if not (math.isfinite(battery_pct) and math.isfinite(flight_time_s)):
        raise ValueError("the status holds a non-finite number")
    return StatusSample(
        received_s=received_s,
        phase=phase,
        battery_pct=battery_pct,
        flight_time_s=flight_time_s,
        refusals=int(data.get("refusals", 0)),
        refusal=str(data.get("refusal", "")),
    )


def refusal_error(commanded: FlightPhase, refusal: str) -> BackendError:
    """The BackendError for a command the status says the robot refused: LOW_BATTERY for a takeoff refused
    with 'motor stop' (a Tello's battery minimum, as the simulator backend reads it), else COMMAND_REFUSED."""
    if commanded is FlightPhase.TAKING_OFF and "motor stop" in refusal.lower():
        return BackendError(
            BackendResult.LOW_BATTERY, commanded.value, refusal, "charge the battery (the drone refused the takeoff)"
        )
    return BackendError(BackendResult.COMMAND_REFUSED, commanded.value, refusal or "refused")


class RosBackend(Backend):
    """A robot through ROS 1 topics; non-blocking takeoff/land, cmd_vel every tick, telemetry stamped on receipt."""

    def __init__(
        self, settings: RosProfile, namespace: str, clock: Clock, *, uri: str = "ros", connect_timeout_s: float = 5.0
    ) -> None:
        self.uri = uri
        self.settings = settings
        self.namespace = namespace
        self.clock = clock
        self.connect_timeout_s = connect_timeout_s
        self.last_error: BackendError | None = None
        self._lock = threading.Lock()
        self._connected = False
        self._odom: OdomSample | None = None
        self._status: StatusSample | None = None
        self._truth: tuple[float, FloatArray, FloatArray] | None = None  # received_s, position, velocity
        self._pending: tuple[FlightPhase, float] | None = None  # commanded phase, when
        self._refusals_seen: int | None = None
        self._takeoff_refusal: BackendError | None = None
        self._emergency_landed_instead = False  # nothing heard the last emergency: the robot was landed instead
        self._publishers: dict[str, Any] = {}
        self._subscribers: list[Any] = []
        self._messages: Any = None
        self.counters = {"odom": 0, "status": 0, "bad_status": 0, "ground_truth": 0, "cmd_vel": 0}

    def topic(self, name: str) -> str:
        """The global name of one of the profile's topics in this backend's namespace."""
        return resolve(self.namespace, name)

    # --- the Backend interface ------------------------------------------------------------------

    def connect(self) -> None:
        """Join the ROS graph, then wait for odom and status and for a subscriber on each command topic."""
        rospy = init_node(NODE_NAME, self.settings.master_timeout_s)
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Empty, String

        self._messages = (Twist, Empty)
        s = self.settings
        self._publishers = {
            "cmd_vel": rospy.Publisher(self.topic(s.cmd_vel_topic), Twist, queue_size=1, tcp_nodelay=True),
            "takeoff": rospy.Publisher(self.topic(s.takeoff_topic), Empty, queue_size=10, tcp_nodelay=True),
            "land": rospy.Publisher(self.topic(s.land_topic), Empty, queue_size=10, tcp_nodelay=True),
            "emergency": rospy.Publisher(self.topic(s.emergency_topic), Empty, queue_size=10, tcp_nodelay=True),
        }
        self._subscribers = [
            rospy.Subscriber(self.topic(s.odom_topic), Odometry, self._on_odom, queue_size=1, tcp_nodelay=True),
            rospy.Subscriber(self.topic(s.status_topic), String, self._on_status, queue_size=1, tcp_nodelay=True),
        ]
        if s.ground_truth_topic:
            self._subscribers.append(
                rospy.Subscriber(
                    self.topic(s.ground_truth_topic), Odometry, self._on_truth, queue_size=1, tcp_nodelay=True
                )
            )
        deadline_s = self.clock.now_s() + self.connect_timeout_s
        waiting = self._still_missing()
        while waiting and self.clock.now_s() < deadline_s:
            threading.Event().wait(0.02)
            waiting = self._still_missing()
        if waiting:
            self._release()
            raise BackendError(
                BackendResult.CONNECTION_FAILED,
                "connect()",
                f"after {self.connect_timeout_s:g} s still waiting for: {'; '.join(waiting)}",
                f"start the robot's node (`handpilot ros-sim --namespace {self.namespace or '/'}` for the simulator) "
                "on the same ROS master, or fix the topic names in the profile's backend.ros; "
                "`rostopic list` shows what is there",
            )
        with self._lock:
            found = None if self._status is None else self._status.phase
        if found in _AIRBORNE:  # another controller's flight, or one left flying: landed, never flown by two
            if found is not FlightPhase.LANDING:
                self._stop_and_land()
            self._release()
            raise BackendError(
                BackendResult.CONNECTION_FAILED,
                "connect()",
                f"the robot under {resolve(self.namespace, '')} was already {found.value.replace('_', ' ')} (its "
                "status said so; another controller may be flying it): told it to land, and not flown from here",
                f"connect again once it is down (`rostopic echo -n 1 {self.topic(self.settings.status_topic)}` shows "
                "its phase)",
            )
        grace_deadline_s = self.clock.now_s() + EMERGENCY_GRACE_S  # its connection may come a moment later
        while not self._emergency_heard() and self.clock.now_s() < grace_deadline_s:
            threading.Event().wait(0.02)
        if not self._emergency_heard():
            warn_on_stderr(
                f"nothing subscribes to {self._publishers['emergency'].resolved_name}: an emergency stop (a second "
                "Ctrl-C) cannot stop the robot's motors, it lands instead; fix backend.ros.emergency_topic if the "
                "driver serves another"
            )
        with self._lock:
            self._connected = True

    def _emergency_heard(self) -> bool:
        return bool(self._publishers["emergency"].get_num_connections())

    def takeoff(self) -> None:
        """Publish ``takeoff`` (only when landed); the phase shows TAKING_OFF from now."""
        self._require_connected("takeoff()")
        with self._lock:
            if self._phase_locked(self.clock.now_s()) is not FlightPhase.LANDED:
                return
            self._pending = (FlightPhase.TAKING_OFF, self.clock.now_s())
            self._takeoff_refusal = None
        self._publish("takeoff", self._messages[1]())

    def takeoff_refusal(self) -> BackendError | None:
        """The robot's refusal of the last takeoff, from its status (``refusal``: ``takeoff: error motor stop``
        is the battery, LOW_BATTERY); None if it took off, was never asked or the status said nothing."""
        with self._lock:
            return self._takeoff_refusal

    def land(self) -> None:
        """Stop, then publish ``land``; safe in any phase (ignored unless taking off or flying)."""
        if not self._connected:
            return
        with self._lock:
            if self._phase_locked(self.clock.now_s()) not in (FlightPhase.TAKING_OFF, FlightPhase.FLYING):
                return
            self._pending = (FlightPhase.LANDING, self.clock.now_s())
        self._stop_and_land()

    def _stop_and_land(self) -> None:
        """A zero ``cmd_vel`` (one holds until the next: stop it now), then ``land``."""
        self._publish("cmd_vel", self._messages[0]())
        self._publish("land", self._messages[1]())

    def emergency(self) -> None:
        """Motors off now: ``emergency`` twice (a lost message must not leave the motors on); with nobody
        subscribed to it (connect warned), a stop and ``land``."""
        if not self._connected:
            return
        if not self._emergency_heard():  # nobody would stop the motors: stop and land, the most there is
            self.last_error = BackendError(
                BackendResult.COMMAND_REFUSED,
                "emergency()",
                f"nothing subscribes to {self._publishers['emergency'].resolved_name}: landed instead",
                "fix backend.ros.emergency_topic to the driver's",
            )
            with self._lock:
                self._pending = (FlightPhase.LANDING, self.clock.now_s())
                self._emergency_landed_instead = True
            self._stop_and_land()
            return
        with self._lock:
            self._pending = (FlightPhase.EMERGENCY, self.clock.now_s())
            self._emergency_landed_instead = False
        for _ in range(2):
            self._publish("emergency", self._messages[1]())

    def send_velocity(self, setpoint: VelocitySetpoint) -> VelocitySetpoint:
        """``cmd_vel`` in the base frame (REP 103, m/s, rad/s), only while flying; returns what went out.

        The linear parts are rounded to ``cmd_vel_resolution_mps`` (the robot's command resolution, a
        Tello's 1 cm/s), so what is returned, in the drone frame, is what the robot flies; hover when
        nothing was sent (not flying).
        """
        if not self._connected:
            return VelocitySetpoint.hover()
        with self._lock:
            if self._phase_locked(self.clock.now_s()) is not FlightPhase.FLYING:
                return VelocitySetpoint.hover()
            yaw_deg = self._odom.attitude_deg[0] if self._odom is not None else 0.0
        linear, yaw_rate_rps = convert.setpoint_to_twist(setpoint, yaw_deg)
        linear = convert.quantised(linear, self.settings.cmd_vel_resolution_mps)
        twist = self._messages[0]()
        twist.linear.x, twist.linear.y, twist.linear.z = linear
        twist.angular.z = yaw_rate_rps
        self._publish("cmd_vel", twist)
        self.counters["cmd_vel"] += 1
        return convert.twist_to_setpoint(linear, yaw_rate_rps, yaw_deg)

    def telemetry(self) -> Telemetry | None:
        """The latest odom and status in SI, stamped with the older of their arrival times; None before both."""
        with self._lock:
            odom, status = self._odom, self._status
            if not self._connected or odom is None or status is None:
                return None
            phase = self._phase_locked(self.clock.now_s())
        yaw_deg, pitch_deg, roll_deg = odom.attitude_deg
        return Telemetry(
            t_s=min(odom.received_s, status.received_s),
            phase=phase,
            velocity_mps=odom.velocity_mps,
            height_m=odom.position_m[2],
            battery_pct=status.battery_pct,
            yaw_deg=yaw_deg,
            pitch_deg=pitch_deg,
            roll_deg=roll_deg,
            flight_time_s=status.flight_time_s,
            extra={
                "odom_right_m": odom.position_m[0],
                "odom_forward_m": odom.position_m[1],
                **{f"{name}_messages": float(count) for name, count in self.counters.items()},
            },
        )

    def close(self) -> None:
        """Land if airborne (waiting, bounded, while the status still arrives), then leave the graph."""
        if not self._connected:
            return
        self.land()
        deadline_s = self.clock.now_s() + CLOSE_WAIT_S
        while self.clock.now_s() < deadline_s:
            with self._lock:
                now_s = self.clock.now_s()
                phase = self._phase_locked(now_s)
                alive = self._status is not None and now_s - self._status.received_s < 1.0
            if phase not in _AIRBORNE or not alive:
                break
            threading.Event().wait(0.05)
        self._release()

    # --- views ------------------------------------------------------------------------------------

    @property
    def phase(self) -> FlightPhase:
        with self._lock:
            return self._phase_locked(self.clock.now_s())

    @property
    def emergency_landed_instead(self) -> bool:
        with self._lock:
            return self._emergency_landed_instead

    def truth(self) -> tuple[FloatArray, FloatArray] | None:
        """The simulator's true position now (its ground truth carried on at its velocity) and velocity (its
        latest ground truth), from one reading; None without one."""
        truth = self._fresh_truth()
        if truth is None:
            return None
        age_s, position_m, velocity_mps = truth
        return np.asarray(position_m + velocity_mps * age_s, dtype=np.float64), np.array(velocity_mps, dtype=np.float64)

    @property
    def truth_position_m(self) -> FloatArray | None:
        """``truth``'s position; None without one."""
        truth = self.truth()
        return None if truth is None else truth[0]

    @property
    def truth_velocity_mps(self) -> FloatArray | None:
        """``truth``'s velocity; None without one."""
        truth = self.truth()
        return None if truth is None else truth[1]

    def _fresh_truth(self) -> tuple[float, FloatArray, FloatArray] | None:
        """(age, position, velocity) of the ground truth, None when there is none under TRUTH_MAX_AGE_S old."""
        with self._lock:
            truth = self._truth
        if truth is None:
            return None
        received_s, position_m, velocity_mps = truth
        age_s = self.clock.now_s() - received_s
        return None if age_s > TRUTH_MAX_AGE_S else (max(age_s, 0.0), position_m, velocity_mps)

    # --- internals --------------------------------------------------------------------------------

    def _phase_locked(self, now_s: float) -> FlightPhase:
        """The commanded phase until the status acknowledges it, else the status's. It lapses only on a status
        received after the command that still does not show it (after ``command_ack_timeout_s``): with no status
        since (the link silent) the last one is older than the command and says nothing of it, so the commanded
        phase stands (was: a failsafe landing showed the status's stale ``taking_off`` 1.5 s after the land)."""
        if not self._connected and self._status is None:
            return FlightPhase.DISCONNECTED
        reported = self._status.phase if self._status is not None else FlightPhase.LANDED
        if self._pending is not None:
            phase, sent_s = self._pending
            answered = self._status is not None and self._status.received_s > sent_s
            if now_s - sent_s <= self.settings.command_ack_timeout_s or not answered:
                return phase
            self._pending = None
            self.last_error = BackendError(
                BackendResult.TIMEOUT,
                f"{phase.value}",
                f"the status still shows {reported.value} {self.settings.command_ack_timeout_s:g} s after the command",
                f"is anything subscribed to {self.topic(self.settings.takeoff_topic)} and {self.topic(self.settings.land_topic)}?",
            )
        return reported

    def _still_missing(self) -> list[str]:
        s = self.settings
        with self._lock:
            missing = [
                f"{self.topic(name)} (no message)"
                for name, sample in ((s.odom_topic, self._odom), (s.status_topic, self._status))
                if sample is None
            ]
        for key in ("cmd_vel", "takeoff", "land"):
            publisher = self._publishers[key]
            if publisher.get_num_connections() == 0:
                missing.append(f"{publisher.resolved_name} (no subscriber)")
        return missing

    def _publish(self, key: str, message: Any) -> None:
        publisher = self._publishers.get(key)
        if publisher is None:
            return
        with contextlib.suppress(Exception):  # a closing graph (rospy.ROSException) never stops the loop
            publisher.publish(message)

    def _on_odom(self, message: Any) -> None:
        try:
            sample = odom_sample(message, self.clock.now_s())
        except (AttributeError, ValueError):
            return
        if not all(math.isfinite(v) for v in (*sample.position_m, *sample.velocity_mps, *sample.attitude_deg)):
            return
        with self._lock:
            self._odom = sample
            self.counters["odom"] += 1

    def _on_status(self, message: Any) -> None:
        try:
            sample = status_sample(message.data, self.clock.now_s())
        except (ValueError, TypeError):
            with self._lock:
                self.counters["bad_status"] += 1
            return
        with self._lock:
            self._status = sample
            self.counters["status"] += 1
            if self._refusals_seen is not None and sample.refusals > self._refusals_seen and self._pending:
                self.last_error = refusal_error(self._pending[0], sample.refusal)
                if self._pending[0] is FlightPhase.TAKING_OFF:
                    self._takeoff_refusal = self.last_error
                self._pending = None
            self._refusals_seen = sample.refusals
            if self._pending is not None and sample.phase in _ACKNOWLEDGED_BY[self._pending[0]]:
                self._pending = None

    def _on_truth(self, message: Any) -> None:
        try:
            sample = odom_sample(message, self.clock.now_s())
        except (AttributeError, ValueError):
            return
        with self._lock:
            self._truth = (sample.received_s, np.array(sample.position_m), np.array(sample.velocity_mps))
            self.counters["ground_truth"] += 1

    def _require_connected(self, origin: str) -> None:
        if not self._connected:
            raise BackendError(BackendResult.CONNECTION_FAILED, origin, "not connected", "call connect() first")

    def _release(self) -> None:
        """Leave the graph: unregister every topic (the node itself lives as long as the process)."""
        for handle in [*self._publishers.values(), *self._subscribers]:
            with contextlib.suppress(Exception):
                handle.unregister()
        self._publishers, self._subscribers = {}, []
        with self._lock:
            self._connected = False
            self._status = None
            self._odom = None


def open_ros(uri: str, profile: Profile, clock: Clock) -> RosBackend:
    """The registry's factory for ``ros`` and ``ros:NAMESPACE`` (rospy itself loads at connect)."""
    settings = profile.backend.ros
    from controller.backends.ros_runtime import require_ros

    require_ros()  # say now, before anything starts, when ROS is not installed
    return RosBackend(
        settings, parse_namespace(uri, settings), clock, uri=uri, connect_timeout_s=profile.backend.connect_timeout_s
    )
