"""Fly a flight plan one control tick at a time: closed loop (the default) or the seed's open loop.

Closed loop, per axis, every tick:
    command = (v_plan + lag * a_plan) / gain  +  clip(k_p * (p_plan - p_estimate), +-max_correction)
The feed-forward inverts the drone's first-order response (``response_lag_s``) and its velocity gain,
which the estimator learns online from the reported velocities (the seed measured 0.78); the
position feedback removes what the model misses. The command is saturated so the expected flown
speed (through the modelled lag, with the learned gain raised by ``GAIN_GUARD`` against a learned
gain that is a little low) stays within the profile's velocity limit, and rounded to the Tello's integer cm/s rc steps;
the estimator is told the command actually sent. There is no integrator, so saturation cannot wind
anything up, and the gain learner never sees a command that was not flown.

Open loop (``--controller open-loop``) is the seed's law: velocity = distance to the next plan sample
/ period, with nothing fed back; it shows the 0.78 shrinkage.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from controller.errors import UsageError
from controller.messages import FlightPlan, FloatArray, Telemetry, VelocitySetpoint
from controller.planning.estimator import CommandAidedEstimator, PositionEstimator
from controller.profile import Profile

RC_STEP_MPS = 0.01  # the Tello's rc takes integer cm/s
RC_LIMIT_MPS = 1.0  # rc -100..100
KINDS = ("closed-loop", "open-loop")
GAIN_GUARD = 1.05  # saturate as if the drone were this much faster than the learned gain says


class Tracker(Protocol):
    """What the daemon steps once per tick after the drone reached its hover height."""

    @property
    def estimate_m(self) -> FloatArray | None: ...

    def start(self, t_s: float) -> None: ...

    def step(self, t_s: float, telemetry: Telemetry | None) -> VelocitySetpoint: ...

    def finished(self, t_s: float) -> bool: ...

    def reference_m(self, t_s: float) -> FloatArray:
        """Where the plan wants the drone at ``t_s`` (held at the end)."""
        ...


def quantise_rc(velocity_mps: FloatArray) -> FloatArray:
    """What the Tello will fly: rounded to whole cm/s and clamped to +-1 m/s."""
    return np.clip(np.round(np.asarray(velocity_mps) / RC_STEP_MPS) * RC_STEP_MPS, -RC_LIMIT_MPS, RC_LIMIT_MPS)


class _PlanClock:
    """The plan's reference at a given time after ``start``: linear between samples, held at the end."""

    def __init__(self, plan: FlightPlan, settle_s: float) -> None:
        if len(plan.t_s) < 2:
            raise UsageError("a flight plan needs at least 2 samples")
        self.plan = plan
        self.settle_s = settle_s
        self.start_s: float | None = None

    def elapsed(self, t_s: float) -> float:
        if self.start_s is None:
            raise UsageError("the tracker was stepped before start()")
        return t_s - self.start_s

    def reference(self, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position, velocity and acceleration the plan wants at ``t_s`` (at rest after the end)."""
        plan = self.plan
        tau = self.elapsed(t_s)
        if tau >= plan.t_s[-1]:
            return plan.position_m[-1].copy(), np.zeros(3), np.zeros(3)
        tau = max(tau, 0.0)
        k = min(int(tau / plan.dt_s), len(plan.t_s) - 2)
        w = (tau - plan.t_s[k]) / plan.dt_s
        arrays = (plan.position_m, plan.velocity_mps, plan.acceleration_mps2)
        p, v, a = ((1.0 - w) * values[k] + w * values[k + 1] for values in arrays)
        return p, v, a

    def finished(self, t_s: float) -> bool:
        return self.start_s is not None and self.elapsed(t_s) >= self.plan.t_s[-1] + self.settle_s - 1e-9


class ClosedLoopTracker:
    """Velocity feed-forward with a learned gain and lag inversion, plus saturated position feedback."""

    def __init__(self, plan: FlightPlan, profile: Profile) -> None:
        control = profile.control
        self._clock = _PlanClock(plan, control.settle_s)
        self._plan = plan
        self._gain_per_s = control.position_gain_per_s
        self._max_correction_mps = control.max_correction_mps
        self._lag_s = control.response_lag_s
        self._initial_gain = control.initial_velocity_gain
        # The learned gain can be a few per cent low (seen: 5 %); the guard keeps the flown speed
        # within the limit then too.
        self._max_velocity_mps = np.array(profile.limits.max_velocity_mps) / GAIN_GUARD
        self._estimator: CommandAidedEstimator | None = None

    @property
    def estimate_m(self) -> FloatArray | None:
        return None if self._estimator is None else self._estimator.position_m

    def start(self, t_s: float) -> None:
        self._clock.start_s = t_s
        self._estimator = CommandAidedEstimator(
            self._plan.position_m[0], t_s, lag_s=self._lag_s, initial_gain=self._initial_gain
        )

    def step(self, t_s: float, telemetry: Telemetry | None) -> VelocitySetpoint:
        estimator = self._estimator
        if estimator is None:
            raise UsageError("the tracker was stepped before start()")
        if telemetry is not None:
            estimator.propagate(max(telemetry.t_s, 0.0))
            estimator.correct(telemetry)
        estimator.propagate(t_s)
        # The command holds for one period: aim the feed-forward at the middle of it.
        position, velocity, acceleration = self._clock.reference(t_s + 0.5 * self._plan.dt_s)
        gain = estimator.gain
        feed_forward = (velocity + self._lag_s * acceleration) / gain
        correction = np.clip(
            self._gain_per_s * (position - estimator.position_m), -self._max_correction_mps, self._max_correction_mps
        )
        low, high = estimator.command_bounds(self._plan.dt_s, self._max_velocity_mps)
        command = quantise_rc(np.clip(feed_forward + correction, low, high))
        estimator.propagate(t_s, command)
        return VelocitySetpoint(float(command[0]), float(command[1]), float(command[2]))

    def finished(self, t_s: float) -> bool:
        return self._clock.finished(t_s)

    def reference_m(self, t_s: float) -> FloatArray:
        return self._clock.reference(t_s)[0]


class OpenLoopTracker:
    """The seed's law: velocity = (next plan point - this plan point) / period, nothing fed back."""

    def __init__(self, plan: FlightPlan, profile: Profile) -> None:
        self._clock = _PlanClock(plan, profile.control.settle_s)
        self._plan = plan
        self._estimator = PositionEstimator()

    @property
    def estimate_m(self) -> FloatArray | None:
        return self._estimator.position_m

    def start(self, t_s: float) -> None:
        self._clock.start_s = t_s
        self._estimator.reset(self._plan.position_m[0])

    def step(self, t_s: float, telemetry: Telemetry | None) -> VelocitySetpoint:
        if telemetry is not None:
            self._estimator.update(telemetry)
        here, _, _ = self._clock.reference(t_s)
        ahead, _, _ = self._clock.reference(t_s + self._plan.dt_s)
        command = quantise_rc((ahead - here) / self._plan.dt_s)
        return VelocitySetpoint(float(command[0]), float(command[1]), float(command[2]))

    def finished(self, t_s: float) -> bool:
        return self._clock.finished(t_s)

    def reference_m(self, t_s: float) -> FloatArray:
        return self._clock.reference(t_s)[0]


def make_tracker(plan: FlightPlan, profile: Profile, kind: str | None = None) -> ClosedLoopTracker | OpenLoopTracker:
    """The tracker ``kind`` ("closed-loop" or "open-loop"; default: the profile's control.controller)."""
    chosen = kind or profile.control.controller
    if chosen == "closed-loop":
        return ClosedLoopTracker(plan, profile)
    if chosen == "open-loop":
        return OpenLoopTracker(plan, profile)
    raise UsageError(f"unknown controller {chosen!r}", f"choose one of {', '.join(KINDS)}")
