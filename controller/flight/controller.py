"""One control tick of the daemon: hand frame -> gestures -> events -> guards -> tracker -> one command.

The controller is pure given its inputs: it reads the clock only through ``now_s`` and does no I/O.
The daemon feeds it the latest hand frame and telemetry each tick and carries out the one
``DroneCommand`` it returns. That makes every scenario testable with a fake clock and makes a replay
give the same command stream every time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol

import numpy as np

from controller.errors import HandpilotError
from controller.flight.safety import Failsafe, SafetyInputs, SafetySupervisor, SafetyVerdict
from controller.flight.statemachine import (
    CAPTURE_STATES,
    CONFIRM_STATES,
    FLYING_STATES,
    Facts,
    FlightStateMachine,
    Transition,
)
from controller.gestures.reader import GestureReader
from controller.messages import (
    Command,
    FlightPhase,
    FlightPlan,
    FloatArray,
    GestureReading,
    HandFrame,
    Pose,
    Telemetry,
    VelocitySetpoint,
)
from controller.perception.camera import CameraModel
from controller.planning.estimator import PositionEstimator
from controller.planning.planner import START_TOLERANCE_M, make_plan
from controller.planning.tracker import Tracker, make_tracker
from controller.planning.volume import box_bounds
from controller.profile import Profile
from controller.trajectory.handpose import estimate_hand_pose
from controller.trajectory.path import PathRecorder
from controller.trajectory.smoothing import smooth

JOG_DIRECTIONS: dict[Command, tuple[float, float, float]] = {
    Command.RIGHT: (1.0, 0.0, 0.0),
    Command.LEFT: (-1.0, 0.0, 0.0),
    Command.FORWARD: (0.0, 1.0, 0.0),
    Command.BACKWARD: (0.0, -1.0, 0.0),
    Command.UP: (0.0, 0.0, 1.0),
    Command.DOWN: (0.0, 0.0, -1.0),
}
HOVER_REACHED_FRACTION = 0.8  # of the takeoff height: when the tracker may start after takeoff
TAKEOFF_STATE_GRACE_S = 1.0  # a state this long after the takeoff command must show it under way
TAKEOFF_GIVE_UP_S = 25.0  # djitellopy allows a takeoff 20 s
LAND_RETRY_S = 3.0  # a drone still reported flying this long after a land command is told again


class GestureSource(Protocol):
    """Turns the newest hand frame into a gesture reading each tick (controller/gestures/reader.py)."""

    def update(self, t_s: float, frame: HandFrame | None) -> GestureReading: ...


class Action(StrEnum):
    """What the daemon must do with the backend this tick."""

    NONE = "none"
    VELOCITY = "velocity"
    TAKEOFF = "takeoff"
    LAND = "land"
    EMERGENCY = "emergency"


@dataclass(frozen=True, slots=True)
class DroneCommand:
    action: Action
    setpoint: VelocitySetpoint | None = None


@dataclass(frozen=True, slots=True)
class TickOutput:
    """Everything one tick decided, for the backend and the flight log."""

    t_s: float
    state: str
    reading: GestureReading
    command: DroneCommand
    verdict: SafetyVerdict
    transitions: tuple[Transition, ...]
    estimate_m: FloatArray | None
    reference_m: FloatArray | None = None  # where the plan wants the drone now (executing only)
    messages: tuple[str, ...] = ()
    finished: bool = False  # the run is over: landed (or never flew) with nothing left to do
    exit_reason: str = ""


@dataclass(slots=True)
class _Capture:
    """The path being drawn while detecting."""

    recorder: PathRecorder
    last_hand_s: float
    last_frame_index: int = -1
    paused: bool = False


@dataclass(slots=True)
class _Flight:
    """The plan being flown and the tracker that flies it."""

    plan: FlightPlan
    takeoff_sent_s: float
    tracker: Tracker | None = None


@dataclass(slots=True)
class _RunState:
    interrupts_seen: int = 0
    failsafe_reason: str = ""
    emergency_sent: bool = False
    ended_by: str = ""
    flew: bool = False
    land_owed: bool = False  # tripped between ticks (a backend failure), so no land was sent with the trip
    messages: list[str] = field(default_factory=list)


class FlightController:
    """The per-tick decision logic; owns the state machine, the guards and the stage objects."""

    def __init__(self, profile: Profile, camera: CameraModel, gestures: GestureSource | None = None) -> None:
        self.profile = profile
        self.camera = camera
        self.gestures = gestures or GestureReader(profile.gestures)
        self.machine = FlightStateMachine()
        self.supervisor = SafetySupervisor(profile.safety, profile.flight_volume)
        self.estimator = PositionEstimator()
        self.plan: FlightPlan | None = None
        self._capture: _Capture | None = None
        self._flight: _Flight | None = None
        self._confirm_entered_s = 0.0
        self._last_command_s: float | None = None
        self._land_sent_s = -math.inf  # no land sent yet
        self._transitions_reported = 0
        self._run = _RunState()

    # --- the tick -----------------------------------------------------------------------------

    def tick(
        self,
        now_s: float,
        frame: HandFrame | None,
        telemetry: Telemetry | None,
        *,
        interrupts: int = 0,
        source_finished: bool = False,
    ) -> TickOutput:
        reading = self.gestures.update(now_s, frame)
        airborne = telemetry is not None and telemetry.airborne
        estimate = self.estimator.update(telemetry) if telemetry is not None else self.estimator.position_m
        verdict = self.supervisor.update(
            now_s,
            SafetyInputs(
                airborne=airborne or self.machine.state_id in FLYING_STATES,
                telemetry=telemetry,
                estimate_m=estimate,
                interrupts=interrupts,
                last_command_s=self._last_command_s,
            ),
        )
        command = self._decide(now_s, frame, telemetry, reading, verdict, interrupts, source_finished)
        if command.action is not Action.NONE:
            self._last_command_s = now_s
        if command.action in (Action.LAND, Action.EMERGENCY):
            self._land_sent_s = now_s
            self._run.land_owed = False
        finished = self._finished(now_s, telemetry, source_finished, interrupts)
        return TickOutput(
            t_s=now_s,
            state=self.machine.state_id,
            reading=reading,
            command=command,
            verdict=verdict,
            transitions=self._take_transitions(),
            estimate_m=None if estimate is None else np.array(estimate),
            reference_m=self._reference_m(now_s),
            messages=self._take_messages(),
            finished=finished,
            exit_reason=self._run.ended_by if finished else "",
        )

    def _reference_m(self, now_s: float) -> FloatArray | None:
        """The plan's position now, while a tracker is flying it."""
        flight = self._flight
        if flight is None or flight.tracker is None or self.machine.state_id != "executing":
            return None
        return np.array(flight.tracker.reference_m(now_s))

    @property
    def failsafe_reason(self) -> str:
        return self._run.failsafe_reason

    def _take_transitions(self) -> tuple[Transition, ...]:
        """The transitions taken since the last tick's output (between ticks too: a backend failure)."""
        taken = tuple(self.machine.history[self._transitions_reported :])
        self._transitions_reported = len(self.machine.history)
        return taken

    def _take_messages(self) -> tuple[str, ...]:
        """What to tell the user this tick, including what happened since the last one."""
        messages = tuple(self._run.messages)
        self._run.messages.clear()
        return messages

    def backend_failed(self, action: Action, error: HandpilotError) -> None:
        """The backend refused or failed a command: airborne, that is a failsafe; on the ground, nothing flies."""
        reason = f"{action.value} failed: {error.message}"
        if self.machine.can("trip"):
            self._trip(reason)
            self._run.land_owed = True
        else:
            self._run.messages.append(reason)

    # --- decisions ----------------------------------------------------------------------------

    def _decide(
        self,
        now_s: float,
        frame: HandFrame | None,
        telemetry: Telemetry | None,
        reading: GestureReading,
        verdict: SafetyVerdict,
        interrupts: int,
        source_finished: bool,
    ) -> DroneCommand:
        m = self.machine
        started = reading.command if reading.command_started else None

        # Guards that always win: emergency, then a forced landing, then the operator's interrupt.
        if verdict.level is Failsafe.EMERGENCY:
            if m.can("trip"):
                self._trip(verdict.reason)
            if not self._run.emergency_sent:
                self._run.emergency_sent = True
                self._run.ended_by = "emergency"
                return DroneCommand(Action.EMERGENCY)
            self._await_ground(now_s, telemetry)
            return DroneCommand(Action.NONE)
        if interrupts > self._run.interrupts_seen:
            self._run.interrupts_seen = interrupts
            self._run.ended_by = self._run.ended_by or "interrupted"
            return self._on_interrupt()
        if verdict.level is Failsafe.LAND and m.state_id in FLYING_STATES:
            self._trip(verdict.reason)
            return DroneCommand(Action.LAND)

        state = m.state_id
        if state == "idle":
            return self._idle(now_s, frame, reading, started)
        if state in CAPTURE_STATES:
            return self._detecting(now_s, frame, reading, started, source_finished)
        if state in CONFIRM_STATES:
            return self._confirm(now_s, telemetry, started, source_finished)
        if state == "executing":
            return self._executing(now_s, telemetry, started, verdict)
        if state == "hover":
            return self._hover(now_s, frame, telemetry, reading, started, verdict, source_finished)
        if self._land_not_taken(now_s, telemetry):
            return DroneCommand(Action.LAND)
        self._await_ground(now_s, telemetry)  # landing or failsafe: nothing else going
        return DroneCommand(Action.NONE)

    def _land_not_taken(self, now_s: float, telemetry: Telemetry | None) -> bool:
        """Landing or failsafe, yet the drone is flying with no land command taken.

        A trip between ticks (a backend failure) sends no land of its own: it is owed at the next tick
        if the drone was last seen flying. A land can also fail: while fresh telemetry still shows plain
        flight, it is sent again ``LAND_RETRY_S`` apart (both backends ignore a land unless flying).
        Stale telemetry proves nothing, so it never repeats a land (``_await_ground`` then waits it out).
        """
        if telemetry is None or telemetry.phase is not FlightPhase.FLYING:
            return False
        if self._run.land_owed:
            return True
        return self._fresh(now_s, telemetry) and now_s - self._land_sent_s > LAND_RETRY_S

    def _fresh(self, now_s: float, telemetry: Telemetry | None) -> bool:
        """Telemetry recent enough (``safety.telemetry_timeout_s``) to say what the drone is doing now."""
        return telemetry is not None and now_s - telemetry.t_s <= self.profile.safety.telemetry_timeout_s

    def _await_ground(self, now_s: float, telemetry: Telemetry | None) -> None:
        """Landing or failsafe ends when the drone reports the ground, or, with no telemetry to say so,
        after ``safety.land_timeout_s`` (the Tello also lands by itself 15 s after the last command)."""
        m = self.machine
        if not m.can("landed"):
            return
        fresh = self._fresh(now_s, telemetry)
        if fresh and telemetry is not None and telemetry.phase in (FlightPhase.LANDED, FlightPhase.EMERGENCY):
            m.fire("landed", f"drone reports {telemetry.phase.value}")
        elif not fresh and now_s - self._land_sent_s > self.profile.safety.land_timeout_s:
            m.fire("landed", f"assumed down: no telemetry {self.profile.safety.land_timeout_s:g} s after landing")

    def _on_interrupt(self) -> DroneCommand:
        m = self.machine
        if m.state_id in ("detecting", "confirm"):
            m.fire("cancel", "interrupt")
        elif m.can("land") and m.state_id != "landing":
            m.fire("land", "interrupt: landing before exit")
            return DroneCommand(Action.LAND)
        return DroneCommand(Action.NONE)

    def _trip(self, reason: str) -> None:
        self._run.failsafe_reason = reason
        self._run.ended_by = self._run.ended_by or "failsafe"
        self.machine.fire("trip", reason)
        self._run.messages.append(f"FAILSAFE: {reason}")

    def _idle(
        self, now_s: float, frame: HandFrame | None, reading: GestureReading, started: Command | None
    ) -> DroneCommand:
        if started is Command.DETECT:
            self._start_capture(now_s, frame, reading)
        return DroneCommand(Action.NONE)

    def _start_capture(self, now_s: float, frame: HandFrame | None, reading: GestureReading) -> None:
        self._capture = _Capture(recorder=PathRecorder(), last_hand_s=now_s)
        self.machine.fire("start_capture", "detect pose held")
        self._add_capture_sample(frame, reading)

    def _on_the_ground_or_holding(self) -> DroneCommand:
        """What capture and confirm send: nothing on the ground; aloft, a hover that keeps the link alive."""
        if self.machine.state_id in FLYING_STATES:
            return DroneCommand(Action.VELOCITY, VelocitySetpoint.hover())
        return DroneCommand(Action.NONE)

    def _land_or_cancel(self, started: Command, cause: str) -> DroneCommand:
        """``stop`` cancels (back to idle, or to hover aloft); ``land`` aloft lands, on the ground it cancels."""
        m = self.machine
        if started is Command.LAND and m.state_id in FLYING_STATES:
            m.fire("land", f"land held: {cause}")
            return DroneCommand(Action.LAND)
        m.fire("cancel", f"{started.value} held: {cause}")
        return self._on_the_ground_or_holding()

    def _source_ended(self, cause: str) -> DroneCommand:
        """The hand source ended: cancel on the ground, land in the air."""
        m = self.machine
        if m.state_id in FLYING_STATES:
            m.fire("land", f"source ended {cause}: landing")
            return DroneCommand(Action.LAND)
        m.fire("cancel", f"source ended {cause}")
        return DroneCommand(Action.NONE)

    def _detecting(
        self,
        now_s: float,
        frame: HandFrame | None,
        reading: GestureReading,
        started: Command | None,
        source_finished: bool,
    ) -> DroneCommand:
        capture = self._capture
        assert capture is not None
        m = self.machine
        if started in (Command.STOP, Command.LAND):
            return self._land_or_cancel(started, "capture cancelled")
        if started is Command.OK:
            self._finish_capture(now_s, capture)
            return self._on_the_ground_or_holding()
        if reading.hand_present:
            capture.last_hand_s = now_s
            capture.paused = False
            self._add_capture_sample(frame, reading)
        else:
            lost_s = now_s - capture.last_hand_s
            if lost_s > self.profile.safety.hand_lost_discard_s:
                m.fire("discard_capture", f"hand lost for {lost_s:.1f} s during capture")
            elif lost_s > self.profile.safety.hand_lost_pause_s and not capture.paused:
                capture.paused = True
                self._run.messages.append("capture paused: hand lost")
        if source_finished and m.state_id in CAPTURE_STATES:
            return self._source_ended("during capture")
        return self._on_the_ground_or_holding()

    def _add_capture_sample(self, frame: HandFrame | None, reading: GestureReading) -> None:
        capture = self._capture
        if capture is None or frame is None or frame.hand is None or reading.pose is not Pose.OPEN_PALM:
            return
        if frame.frame_index == capture.last_frame_index:
            return  # the same frame seen on a second tick adds nothing
        capture.last_frame_index = frame.frame_index
        if frame.analysis is not None:
            pose = frame.analysis.palm  # PnP done beside perception, with the camera that saw the frame
        else:
            pose = estimate_hand_pose(
                frame.hand, self.camera, frame.t_s, hand_size_scale=self.profile.trajectory.hand_size_scale
            )
        if pose is not None:
            capture.recorder.add(frame.t_s, pose)

    def _finish_capture(self, now_s: float, capture: _Capture) -> None:
        facts = Facts(plan_ready=False)
        cause = "ok held"
        try:
            start_m = None  # on the ground: the plan starts at the hover point after takeoff
            if self.machine.state_id in FLYING_STATES:
                start_m = self.estimator.position_m
                if start_m is None:
                    raise HandpilotError("no position estimate to start the plan from")
            raw = capture.recorder.finish(self.profile.trajectory)
            self.plan = make_plan(smooth(raw, self.profile.trajectory), self.profile, start_m)
            facts = Facts(plan_ready=True)
            cause = f"ok held: plan of {self.plan.duration_s:.1f} s, {self.plan.length_m:.2f} m"
            self._run.messages.append(plan_summary(self.plan))
        except HandpilotError as exc:
            cause = f"path rejected: {exc.message}"
            self._run.messages.append(cause)
        transition = self.machine.fire("finish_capture", cause, facts)
        if transition.target in CONFIRM_STATES:
            self._confirm_entered_s = now_s

    def _confirm(
        self, now_s: float, telemetry: Telemetry | None, started: Command | None, source_finished: bool
    ) -> DroneCommand:
        m = self.machine
        aloft = m.state_id in FLYING_STATES
        if started is Command.OK:
            allowed, why = self.supervisor.takeoff_check(now_s, telemetry)
            if allowed and aloft:
                allowed, why = self._aloft_flight_check(now_s)
            doing = "flying the new plan" if aloft else "taking off"
            cause = f"second ok held: {doing}" if allowed else f"{'flight' if aloft else 'takeoff'} refused: {why}"
            if not allowed:
                self._run.messages.append(cause)
            facts = Facts(flight_allowed=allowed) if aloft else Facts(takeoff_allowed=allowed)
            transition = m.fire("confirm_plan", cause, facts)
            if transition.target == "executing":
                assert self.plan is not None
                self._flight = _Flight(plan=self.plan, takeoff_sent_s=now_s)
                self._run.flew = True
                if not aloft:
                    return DroneCommand(Action.TAKEOFF)
                self._flight.tracker = make_tracker(self.plan, self.profile)  # airborne: no takeoff to wait for
                self._flight.tracker.start(now_s)
            return self._on_the_ground_or_holding()
        if started in (Command.STOP, Command.LAND):
            return self._land_or_cancel(started, "plan cancelled")
        if now_s - self._confirm_entered_s > self.profile.control.confirm_timeout_s:
            m.fire("confirm_timeout", f"no second ok within {self.profile.control.confirm_timeout_s:g} s")
        elif source_finished:
            return self._source_ended("before confirmation")
        return self._on_the_ground_or_holding()

    def _aloft_flight_check(self, now_s: float) -> tuple[bool, str]:
        """Aloft, the plan starts where the drone was when it was made, so it must still be there, and
        the whole plan must fit in the flight time left (else the guard would land it halfway)."""
        assert self.plan is not None
        here = self.estimator.position_m
        if here is None:
            return False, "no position estimate"
        moved_m = float(np.linalg.norm(here - self.plan.position_m[0]))
        if moved_m > START_TOLERANCE_M:
            return False, f"the drone moved {moved_m:.2f} m since the plan was made; draw the path again"
        left_s = self.supervisor.flight_time_left_s(now_s)
        if self.plan.duration_s > left_s:
            return False, (
                f"the plan takes {self.plan.duration_s:.1f} s and only {max(left_s, 0.0):.1f} s of flight time"
                f" (safety.max_flight_time_s) is left; land first"
            )
        return True, "ok"

    def _executing(
        self, now_s: float, telemetry: Telemetry | None, started: Command | None, verdict: SafetyVerdict
    ) -> DroneCommand:
        m = self.machine
        flight = self._flight
        assert flight is not None
        if started is Command.LAND:
            m.fire("land", "land held")
            return DroneCommand(Action.LAND)
        if started is Command.STOP:
            m.fire("halt", "stop held: hovering")
            return DroneCommand(Action.VELOCITY, VelocitySetpoint.hover())
        if flight.tracker is None:
            failure = self._takeoff_failure(now_s, flight.takeoff_sent_s, telemetry)
            if failure:
                self._trip(failure)
                return DroneCommand(Action.LAND)
            if not self._hover_reached(telemetry):
                return DroneCommand(Action.NONE)  # the takeoff is still climbing
            flight.tracker = make_tracker(flight.plan, self.profile)
            flight.tracker.start(now_s)
        setpoint = flight.tracker.step(now_s, telemetry)
        if flight.tracker.finished(now_s):
            m.fire("plan_complete", f"plan flown in {flight.plan.duration_s:.1f} s")
            setpoint = VelocitySetpoint.hover()
        if verdict.level is Failsafe.HOVER:
            setpoint = VelocitySetpoint.hover()
        return DroneCommand(Action.VELOCITY, setpoint)

    def _takeoff_failure(self, now_s: float, sent_s: float, telemetry: Telemetry | None) -> str:
        """Why the takeoff has failed ("" while it may still succeed): the drone, reporting well after the
        command, is still on the ground, or it has not reached hover height in ``TAKEOFF_GIVE_UP_S``."""
        reported_after = telemetry is not None and telemetry.t_s > sent_s + TAKEOFF_STATE_GRACE_S
        if reported_after and telemetry is not None and telemetry.phase is FlightPhase.LANDED:
            return "takeoff failed: the drone is still on the ground"
        if now_s - sent_s > TAKEOFF_GIVE_UP_S:
            return f"takeoff failed: no hover height after {TAKEOFF_GIVE_UP_S:g} s"
        return ""

    def _hover_reached(self, telemetry: Telemetry | None) -> bool:
        if telemetry is None or telemetry.phase is not FlightPhase.FLYING:
            return False
        return telemetry.height_m >= HOVER_REACHED_FRACTION * self.profile.flight_volume.takeoff_height_m

    def _hover(
        self,
        now_s: float,
        frame: HandFrame | None,
        telemetry: Telemetry | None,
        reading: GestureReading,
        started: Command | None,
        verdict: SafetyVerdict,
        source_finished: bool,
    ) -> DroneCommand:
        m = self.machine
        if started is Command.LAND:
            m.fire("land", "land held")
            return DroneCommand(Action.LAND)
        if source_finished:
            m.fire("land", "source ended: landing")
            return DroneCommand(Action.LAND)
        if started is Command.DETECT:  # draw the next path without landing; the drone holds its position
            self._start_capture(now_s, frame, reading)
            return DroneCommand(Action.VELOCITY, VelocitySetpoint.hover())
        setpoint = VelocitySetpoint.hover()
        direction = JOG_DIRECTIONS.get(reading.command) if reading.command is not None else None
        if direction is not None and verdict.level < Failsafe.HOVER:
            setpoint = self._jog(direction)
        return DroneCommand(Action.VELOCITY, setpoint)

    def _jog(self, direction: tuple[float, float, float]) -> VelocitySetpoint:
        """A jog at the profile speed, refused along any axis that would leave the volume."""
        speed = self.profile.control.jog_speed_mps
        velocity = np.array(direction) * speed
        position = self.estimator.position_m
        if position is not None:
            low, high = box_bounds(self.profile.flight_volume)
            ahead = position + velocity * 0.5  # half a second of travel must stay inside
            velocity[(ahead < low) & (velocity < 0)] = 0.0
            velocity[(ahead > high) & (velocity > 0)] = 0.0
        return VelocitySetpoint(float(velocity[0]), float(velocity[1]), float(velocity[2]))

    def on_ground(self, now_s: float, telemetry: Telemetry | None) -> bool:
        """On the ground as far as anyone can know: telemetry says so, or none is arriving and the
        state machine has seen the landing through (see ``_await_ground``)."""
        if telemetry is None or not telemetry.airborne:
            return True
        stale = now_s - telemetry.t_s > self.profile.safety.telemetry_timeout_s
        return stale and self.machine.state_id == "idle"

    def _finished(self, now_s: float, telemetry: Telemetry | None, source_finished: bool, interrupts: int) -> bool:
        if self.machine.state_id != "idle":
            return False
        if not self.on_ground(now_s, telemetry):
            return False
        if self._run.ended_by in ("failsafe", "emergency", "interrupted"):
            return True
        if interrupts:
            self._run.ended_by = "interrupted"
            return True
        if source_finished:
            self._run.ended_by = self._run.ended_by or ("flight complete" if self._run.flew else "source ended")
            return True
        return False


def plan_summary(plan: FlightPlan) -> str:
    """The plan as the user sees it in confirm: size, duration, speed."""
    extent = np.ptp(plan.position_m, axis=0)
    speed = np.linalg.norm(plan.velocity_mps, axis=1)
    return (
        f"plan: {plan.duration_s:.1f} s, {plan.length_m:.2f} m, box {extent[0]:.2f} x {extent[1]:.2f} x "
        f"{extent[2]:.2f} m (right x forward x up), max speed {speed.max():.2f} m/s, scale {plan.scale:.2f}"
        + (f" ({'; '.join(plan.notes)})" if plan.notes else "")
        + " - hold ok to fly, fist to cancel"
    )
