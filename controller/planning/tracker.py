"""Fly a flight plan one control tick at a time: closed loop (the default) or the seed's open loop.

Closed loop, per axis, every tick (gain, lag and delay from the estimator's identified plant):
    command = (v_plan + lag * a_plan)(t + delay) / gain  +  clip(k_p * (p_plan - p_predicted)(t + delay), +-max)
The feed-forward inverts the drone's response: its velocity gain, its first-order lag and its
command delay, identified in flight (controller/planning/identifier.py; the profile's values are
only the prior). The feedback compares the plan with where the commands already sent will take the
drone when this one starts to act (a Smith predictor: the delay is taken out of the loop) and removes
what the model misses. The command is saturated so the expected flown speed (through the modelled
lag, with the gain raised by ``GAIN_GUARD`` against one a little low) stays within the profile's
velocity limit. That command is then sent through the identified rc deadband (``PlantModel.compensated``:
a non-zero axis gets the deadband added to its magnitude, a zero stays 0), and the estimator models what the
deadband leaves of what was sent. There is no integrator, so saturation cannot wind anything up. The tracker owns no
estimate: it reads the flight's one ``PositionEstimator``, which the controller keeps up to date and
tells what the backend really sent (device rounding is the backend's business). A drone not yet
identified first flies an identification hop (``identifier.identification_hop``) before the plan.

Open loop (``--controller open-loop``) is the seed's law: velocity = distance to the next plan sample
/ period, with nothing fed back; it shows the 0.78 shrinkage.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from controller.errors import UsageError
from controller.messages import FlightPlan, Vector3, VelocitySetpoint
from controller.planning.estimator import PositionEstimator
from controller.planning.excitation import with_excitation
from controller.planning.identifier import PlantIdentifier, with_identification_hop
from controller.profile import Profile

KINDS = ("closed-loop", "open-loop")
GAIN_GUARD = 1.05  # saturate as if the drone were this much faster than the learned gain says


class Tracker(Protocol):
    """What the daemon steps once per tick after the drone reached its hover height."""

    def start(self, t_s: float) -> None: ...

    def step(self, t_s: float, estimator: PositionEstimator) -> VelocitySetpoint:
        """The command for the period starting at ``t_s``, from the estimate already updated to ``t_s``."""
        ...

    def finished(self, t_s: float) -> bool: ...

    def reference_m(self, t_s: float) -> Vector3:
        """Where the plan wants the drone at ``t_s`` (held at the end), as plain floats."""
        ...


_AT_REST: Vector3 = (0.0, 0.0, 0.0)


class _PlanClock:
    """The plan's reference at a given time after ``start``: linear between samples, held at the end.

    The samples are kept as plain floats: they are read several times a tick, where numpy's cost per
    call on three numbers is most of the work; two samples are mixed linearly, ``(1 - w) * before + w * after``,
    written out where they are read (a helper's call each time was a fifth of the tracker's calls).
    """

    def __init__(self, plan: FlightPlan, settle_s: float) -> None:
        if len(plan.t_s) < 2:
            raise UsageError("a flight plan needs at least 2 samples")
        self.plan = plan
        self.settle_s = settle_s
        self.start_s: float | None = None
        self._t_s: list[float] = plan.t_s.tolist()
        self._last_k = len(self._t_s) - 2  # the last sample that has a next one
        self._position_m: list[list[float]] = plan.position_m.tolist()
        self._velocity_mps: list[list[float]] = plan.velocity_mps.tolist()
        self._acceleration_mps2: list[list[float]] = plan.acceleration_mps2.tolist()

    def _place(self, t_s: float) -> tuple[int, float] | None:
        """Where ``t_s`` falls in the plan: the sample before it and the next one's weight (None: at or after
        the end). Comparisons stand for max() and min(): the tick reads this three times, where calls are the cost."""
        if self.start_s is None:
            raise UsageError("the tracker was stepped before start()")
        tau = t_s - self.start_s
        if tau >= self._t_s[-1]:
            return None
        tau = 0.0 if tau < 0.0 else tau
        k = int(tau / self.plan.dt_s)
        k = self._last_k if self._last_k < k else k
        w = (tau - self._t_s[k]) / self.plan.dt_s
        return k, 0.0 if w < 0.0 else 1.0 if w > 1.0 else w  # between the two samples, never beyond them

    def position(self, t_s: float) -> Vector3:
        """Where the plan wants the drone at ``t_s`` (held at the end)."""
        at = self._place(t_s)
        if at is None:
            x, y, z = self._position_m[-1]
            return x, y, z
        k, w = at
        (x0, y0, z0), (x1, y1, z1), v = self._position_m[k], self._position_m[k + 1], 1.0 - w
        return v * x0 + w * x1, v * y0 + w * y1, v * z0 + w * z1

    def motion(self, t_s: float) -> tuple[Vector3, Vector3]:
        """The velocity and acceleration the plan wants at ``t_s`` (at rest after the end)."""
        at = self._place(t_s)
        if at is None:
            return _AT_REST, _AT_REST
        k, w = at
        (vx0, vy0, vz0), (vx1, vy1, vz1) = self._velocity_mps[k], self._velocity_mps[k + 1]
        (ax0, ay0, az0), (ax1, ay1, az1) = self._acceleration_mps2[k], self._acceleration_mps2[k + 1]
        v = 1.0 - w
        return (v * vx0 + w * vx1, v * vy0 + w * vy1, v * vz0 + w * vz1), (
            v * ax0 + w * ax1,
            v * ay0 + w * ay1,
            v * az0 + w * az1,
        )

    def finished(self, t_s: float) -> bool:
        return self.start_s is not None and t_s - self.start_s >= self.end_s

    @property
    def end_s(self) -> float:
        """When, after ``start``, the plan and its settling are over (less a nanosecond of rounding)."""
        return self._t_s[-1] + self.settle_s - 1e-9


@dataclass(frozen=True, slots=True)
class TrackedPlans:
    """What the closed-loop tracker flies a plan by: the plan after its identification hop (a drone not yet
    identified), and each with the drift's excitation wobble (``excitation.with_excitation``: what it aims at)."""

    hopped: FlightPlan
    hopped_aim: FlightPlan
    aim: FlightPlan


def tracked_plans(plan: FlightPlan, profile: Profile) -> TrackedPlans:
    """The hop and the wobbles of ``plan``: planning, made off the tick by the flight loop's planner."""
    hopped = with_identification_hop(plan, profile)
    return TrackedPlans(hopped, with_excitation(hopped, profile), with_excitation(plan, profile))


class ClosedLoopTracker:
    """Velocity feed-forward with a learned gain and lag inversion, plus saturated position feedback."""

    def __init__(
        self,
        plan: FlightPlan,
        profile: Profile,
        identifier: PlantIdentifier | None = None,
        prepared: TrackedPlans | None = None,
    ) -> None:
        """``prepared``: ``tracked_plans(plan, profile)``, made beforehand (else made here, when it is flown)."""
        control = profile.control
        prepared = prepared if prepared is not None else tracked_plans(plan, profile)
        aim = prepared.aim
        if identifier is None or not identifier.settled:  # a drone not yet identified first hops to show who it is
            plan, aim = prepared.hopped, prepared.hopped_aim
        self._clock = _PlanClock(aim, control.settle_s)  # what it aims at: the plan and the wobble
        self._reference = _PlanClock(plan, control.settle_s)  # what it is judged against: the plan itself
        # ``reference_m`` is the plan's own position, bound once (no wrapper's call: the tick reads it every tick)
        self.reference_m: Callable[[float], Vector3] = self._reference.position
        self._end_s = self._clock.end_s
        self._plan = plan
        self._gain_per_s = control.position_gain_per_s
        self._max_correction_mps = control.max_correction_mps
        # The learned gain can be a few per cent low (seen: 5 %); the guard keeps the flown speed
        # within the limit then too.
        x, y, z = (np.array(profile.limits.max_velocity_mps) / GAIN_GUARD).tolist()
        self._max_velocity_mps: Vector3 = (x, y, z)

    def start(self, t_s: float) -> None:
        self._clock.start_s = self._reference.start_s = t_s

    def step(self, t_s: float, estimator: PositionEstimator) -> VelocitySetpoint:
        model = estimator.model
        # The command acts from one delay ahead and holds for one period: aim the feed-forward at the
        # middle of that, the feedback at its start (both refuse a step before start()).
        velocity, acceleration = self._clock.motion(t_s + model.delay_s + 0.5 * self._plan.dt_s)
        position = self._clock.position(t_s + model.delay_s)
        predicted = estimator.predicted_m(model.delay_s)
        low, high = estimator.command_bounds(self._plan.dt_s, self._max_velocity_mps, model.delay_s)
        limit = self._max_correction_mps
        command = [0.0, 0.0, 0.0]
        for axis in range(3):
            feed_forward = (velocity[axis] + model.time_constant_s * acceleration[axis]) / model.velocity_gain
            # min(max(value, low), high) as comparisons, the same result: six clamps a tick, where calls are the cost
            correction = self._gain_per_s * (position[axis] - predicted[axis])
            correction = -limit if correction < -limit else correction
            correction = limit if correction > limit else correction
            value = feed_forward + correction
            value = low[axis] if value < low[axis] else value
            command[axis] = high[axis] if value > high[axis] else value
        if model.deadband_mps:  # through the drone's deadband: what is sent flies the command computed (the
            # bounds are the flown speed's); without one (most drones, asked every tick) no call
            right, forward, up = model.compensated((command[0], command[1], command[2]))
            return VelocitySetpoint(right, forward, up)
        return VelocitySetpoint(command[0], command[1], command[2])

    def finished(self, t_s: float) -> bool:
        # ``_PlanClock.finished`` written out: the loop asks every tick, where calls are the cost
        start_s = self._clock.start_s
        return start_s is not None and t_s - start_s >= self._end_s


class OpenLoopTracker:
    """The seed's law: velocity = (next plan point - this plan point) / period, nothing fed back."""

    def __init__(self, plan: FlightPlan, profile: Profile) -> None:
        self._clock = _PlanClock(plan, profile.control.settle_s)
        self._plan = plan

    def start(self, t_s: float) -> None:
        self._clock.start_s = t_s

    def step(self, t_s: float, estimator: PositionEstimator) -> VelocitySetpoint:
        here = self._clock.position(t_s)
        ahead = self._clock.position(t_s + self._plan.dt_s)
        dt_s = self._plan.dt_s
        return VelocitySetpoint((ahead[0] - here[0]) / dt_s, (ahead[1] - here[1]) / dt_s, (ahead[2] - here[2]) / dt_s)

    def finished(self, t_s: float) -> bool:
        return self._clock.finished(t_s)

    def reference_m(self, t_s: float) -> Vector3:
        return self._clock.position(t_s)


def make_tracker(
    plan: FlightPlan,
    profile: Profile,
    kind: str | None = None,
    identifier: PlantIdentifier | None = None,
    prepared: TrackedPlans | None = None,
) -> ClosedLoopTracker | OpenLoopTracker:
    """The tracker ``kind`` ("closed-loop" or "open-loop"; default: the profile's control.controller).

    ``identifier``: what is known of this drone so far (closed loop; an identified drone needs no hop).
    ``prepared``: ``tracked_plans(plan, profile)``, if it was made beforehand (off the tick).
    """
    chosen = kind or profile.control.controller
    if chosen == "closed-loop":
        return ClosedLoopTracker(plan, profile, identifier, prepared)
    if chosen == "open-loop":
        return OpenLoopTracker(plan, profile)
    raise UsageError(f"unknown controller {chosen!r}", f"choose one of {', '.join(KINDS)}")
