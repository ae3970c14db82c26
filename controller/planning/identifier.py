"""Who the drone is: its velocity gain, time constant, command delay and rc deadband, identified in flight.

The plant, per axis: the drone flies ``gain * lag(deadband(command sent delay_s ago))`` (a first-order lag
of time constant ``time_constant_s``; the deadband takes ``deadband_mps`` off a command's magnitude, all
of a smaller one), and reports that velocity quantised to whole dm/s at about 10 Hz.
No two Tellos share these numbers (battery, payload, firmware, the Wi-Fi link), so the tracker does
not assume them: ``PlantIdentifier`` fits them to the commands sent and the velocities reported.

Method (output error over a bank, so the quantised reports are never fed back into the model):
every candidate (time constant, delay) of a fixed grid predicts the unit-gain velocity at each
report's time, exactly, from the commands sent before the report (they are piecewise constant). For each
candidate, exponentially forgotten sums give the least-squares gain and the residual; the candidate
with the smallest residual wins, refined between grid points by a parabola. The deadband is a second
regressor beside the gain: a command u beyond it flies ``lag(u) - deadband * lag(sign u)``, so each
candidate also predicts the lag of the commands' signs, and the sums fit ``deadband`` (bounded to
``DEADBAND_RANGE_MPS``) with the gain. (Commands inside the deadband are what this misreads; the
tracker's compensation sends none but 0 once the deadband is known.) Quantisation acts as
noise of 0.029 m/s rms per report, the same for every candidate, so it does not bias the choice.
How the reports are rounded (quantised.RULES) is a choice between the two rules' fits, by their log Bayes factor
plus the heights' (height_evidence.py: the takeoff's climb tells it before a command is fitted).

The tracker flies what ``model`` says. That is the prior (the profile's ``control`` section) until
the data carry enough excitation, then it moves towards the identified values at a bounded rate,
and stays inside fixed bounds: a bad estimate can cost accuracy, never stability.

The fit never runs on the control tick: ``command`` and ``observe`` only queue what they are given,
and each command hands the queue to ``worker`` (the daemon's identification thread on the real
clock); ``model`` is read at any time and is whatever the worker last published. Without a worker
(a simulated clock, the tests) the queue is processed at once, so a replay stays exact.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from controller.messages import FlightPhase, FlightPlan, FloatArray, Telemetry, Vector3, frozen_array
from controller.planning.height_evidence import HeightEvidence
from controller.planning.quantised import RULES, VELOCITY_STEP_MPS, cell_ends, cell_moments, log_cell_mass
from controller.planning.retiming import approach
from controller.planning.volume import box_bounds, wall_margin_m
from controller.profile import Profile
from controller.scheduling import Worker

TIME_CONSTANT_RANGE_S = (0.05, 0.7)  # the candidates' range, and the model's bounds
DELAY_RANGE_S = (0.0, 0.7)  # a busy Wi-Fi link: 0.5 s round trips (docs/planning.md)
NEGATIVE_DELAYS_S = 0.025  # the search also tries delays this far below 0 (a fitting device, never flown): a
# drone without delay would otherwise sit on the grid's edge, and its fits, clipped to >= 0, trade lag for delay
GAIN_RANGE = (0.3, 2.0)
DEADBAND_RANGE_MPS = (0.0, 0.08)  # the candidates' range: no source gives a Tello's (docs/simulator.md)
DEADBAND_RATE_MPS = 0.05  # m/s per s: how fast the flown model's deadband may move
DEADBAND_EVIDENCE_M2PS2 = 0.025  # the residual a deadband must take away (a drone without one: up to 0.014 seen)
DEADBAND_MIN_MPS = 0.01  # a deadband read below this (one rc step, the rounding's own size) is flown as none
TIME_CONSTANT_COUNT = 25  # geometric grid: about 11 % apart
DELAY_STEP_S = 0.025
MIN_EXPLAINED = 0.48  # a fit explaining less of the reports than this is no plant's: weak drones' explain 0.53-0.95
# (0.53 at every bound: gain 0.3, lag 0.7 s, delay 0.5 s), ones whose commands arrive 2 s late (past DELAY_RANGE_S)
# 0.32-0.44 at gain 0.78; at gain 0.5, 0.54-0.58, read weak (docs/planning.md)
MIN_EXCITATION_M2PS2 = 0.4  # sum of squared modelled unit-gain speeds before the data may be believed
LONGEST_DELAY_EXCITATION_M2PS2 = 0.1  # ... and at the longest delay, before a fit at the gain's bound is: the reports
# have begun to show what was sent that long ago (0.4 there held it until a drone 2 s late tripped the following guard)
MIN_SPEED_MPS = 0.05  # a report whose every prediction is slower than this carries no information
FORGET_S = 40.0  # the sums forget with this time constant (a battery that sags changes the gain)
GAIN_RATE_PER_S = 1.0  # how fast the flown model may move towards the identified one at first ...
TIME_CONSTANT_RATE = 1.0  # s per s
DELAY_RATE = 0.5  # s per s
REFINE_RATE = 0.1  # ... and, once it has reached it, this fraction of those rates (refinement, not a leap)
TIME_TOLERANCE_S = 1e-9  # instants closer than this are one instant
HISTORY_S = 1.5  # commands older than the longest delay by this much are dropped
GAIN_WINDOW = 300  # reports kept for the cell-likelihood gain of the winning candidate
FIT_NOISE_MPS = 0.015  # noise on a velocity before it is rounded, for the gain: the report's and the model's own
GAIN_MIN_SPEED_MPS = 0.1  # the cells fit the gain once 5 modelled speeds reach this
DRIFT_PRIOR_MPS = 0.003  # the gain's fit holds a steady drift beside it, of about this size
NEWTON_STEPS = 8  # the gain's fit converges in 3-5
REPORT_NOISE_M2PS2 = 0.0025  # squared error of one 3-axis report from dm/s rounding (3 x 0.1^2 / 12)
PRIOR_REPORTS = 2.0  # at first the prior weighs as much as this many reports at one standard deviation off ...
PRIOR_FADE_REPORTS = 10.0  # ... and fades with the reports that carry information (it would bias the end)
PRIOR_LOG_TIME_CONSTANT_STD = 0.7  # about a factor of 2
PRIOR_DELAY_STD_S = 0.1
GRAVITY_MPS2 = 9.81
ATTITUDE_WEIGHT = 0.1  # a tilt report (whole degrees: 0.05 m/s^2 rms) against a velocity report (0.029 m/s rms)
# How the drone rounds its speed reports (quantised.RULES): the prior odds for rounding to the nearest (what the
# simulator and the estimator assumed before), and the posterior odds the reports must give truncation toward zero
# before they are read that way: a log Bayes factor above log(10 x 100).
ROUNDING_PRIOR_ODDS = 10.0
ROUNDING_SWITCH_ODDS = 100.0
ROUNDING_SWITCH_LOG_FACTOR = math.log(ROUNDING_PRIOR_ODDS * ROUNDING_SWITCH_ODDS)


@dataclass(frozen=True, slots=True)
class PlantModel:
    """The drone's velocity response: flown = gain x first-order lag (time constant) of the command delayed."""

    velocity_gain: float
    time_constant_s: float
    delay_s: float = 0.0
    speed_report_rounding: str = RULES[0]  # how its speed reports reach whole dm/s (quantised.RULES)
    deadband_mps: float = 0.0  # each axis's command flies only beyond this (a smaller one flies nothing)

    def as_json(self) -> dict[str, float | str]:
        return {
            "velocity_gain": round(self.velocity_gain, 4),
            "time_constant_s": round(self.time_constant_s, 4),
            "delay_s": round(self.delay_s, 4),
            "speed_report_rounding": self.speed_report_rounding,
            "deadband_mps": round(self.deadband_mps, 4),
        }

    def compensated(self, flown_mps: Vector3) -> Vector3:
        """The command that flies ``flown_mps`` (before the gain) through the deadband: each non-zero axis's
        magnitude plus the deadband; a zero stays 0 (a hover is never turned into a push)."""
        band = self.deadband_mps
        if band == 0.0:
            return flown_mps
        x, y, z = flown_mps
        return (
            x + band if x > 0.0 else x - band if x < 0.0 else 0.0,
            y + band if y > 0.0 else y - band if y < 0.0 else 0.0,
            z + band if z > 0.0 else z - band if z < 0.0 else 0.0,
        )

    def bounded(self) -> PlantModel:
        """The model clipped to the ranges the identifier searches."""
        return PlantModel(
            velocity_gain=float(np.clip(self.velocity_gain, *GAIN_RANGE)),
            time_constant_s=float(np.clip(self.time_constant_s, *TIME_CONSTANT_RANGE_S)),
            delay_s=float(np.clip(self.delay_s, *DELAY_RANGE_S)),
            speed_report_rounding=self.speed_report_rounding,
            deadband_mps=float(np.clip(self.deadband_mps, *DEADBAND_RANGE_MPS)),
        )


def cell_likelihood_gain(model: FloatArray, measured: FloatArray, fallback: float, rule: str) -> tuple[float, float]:
    """The gain under which the reported rounding cells are most likely, a horizontal drift fitted beside it,
    and that maximum's log posterior (reports read by ``rule``, quantised.RULES).

    ``model``, ``measured``: (reports, 3 axes), the unit-gain modelled velocities and the reports. Each
    report y says that the truth plus the report's noise (``FIT_NOISE_MPS``) lay within y's cell (y +- half a
    step when rounded to the nearest), the truth being gain x model plus, on the horizontal axes, a steady drift (a nuisance here,
    held near 0 by its prior ``DRIFT_PRIOR_MPS``: the estimator learns the drift itself).
    Least squares on y itself is biased wherever a speed dwells in one cell (a steady 0.12 m/s is always
    reported 0.1); the middle of the gains consistent with every cell (the rule before) leapt when one
    report moved an end of that range (0.787 to 0.843 in one report, seen); a drift left out of the fit
    shows as gain on a path flown mostly one way. The log-likelihood of interval-censored Gaussian reports
    is concave in (gain, drift): Newton's method, with halved steps, finds its maximum.
    """
    rows, axes = model.shape
    # The predicted velocity is design @ (gain, drift right, drift forward): per report and axis one row.
    per_axis = np.zeros((rows, axes, 3))
    per_axis[:, :, 0] = model
    per_axis[:, 0, 1] = 1.0
    per_axis[:, 1, 2] = 1.0
    design = per_axis.reshape(-1, 3)
    cell_lower, cell_upper = cell_ends(measured.reshape(-1), rule)
    variance = FIT_NOISE_MPS**2
    prior = np.array([0.0, 1.0, 1.0]) / DRIFT_PRIOR_MPS**2

    def objective(theta: FloatArray) -> float:
        mean = design @ theta
        upper = (cell_upper - mean) / FIT_NOISE_MPS
        lower = (cell_lower - mean) / FIT_NOISE_MPS
        return float(np.sum(log_cell_mass(upper, lower)) - 0.5 * np.sum(prior * theta * theta))

    theta = np.array([fallback, 0.0, 0.0])
    value = objective(theta)
    for _ in range(NEWTON_STEPS):
        shift, ratio = cell_moments(design @ theta, np.full(len(cell_lower), variance), cell_lower, cell_upper)
        gradient = design.T @ (shift / variance) - prior * theta
        hessian = (design * ((1.0 - ratio) / variance)[:, None]).T @ design + np.diag(prior)
        if hessian[0, 0] <= 0.0:
            return fallback, value
        step = np.linalg.solve(hessian + 1e-12 * np.eye(3), gradient)
        for _ in range(20):  # halve the step until the likelihood rises (it is concave: it will)
            candidate = theta + step
            candidate_value = objective(candidate)
            if candidate_value >= value:
                break
            step = 0.5 * step
        else:
            break
        theta, value = candidate, candidate_value
        if abs(step[0]) < 1e-6:
            break
    return float(np.clip(theta[0], *GAIN_RANGE)), value


Sums = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, float]


def _no_sums(delays: int, taus: int) -> Sums:
    zeros = np.zeros((delays, taus))
    return zeros, zeros, zeros, zeros, zeros, 0.0


def _forgotten(sums: Sums, forget: float, new: Sums) -> Sums:
    """The sums, forgotten by ``forget``, plus this report's."""
    mm, ms, ss, my, sy, yy = sums
    new_mm, new_ms, new_ss, new_my, new_sy, new_yy = new
    return (forget * mm + new_mm, forget * ms + new_ms, forget * ss + new_ss, forget * my + new_my,
            forget * sy + new_sy, forget * yy + new_yy)  # fmt: skip


def _deadband_fits(
    mm: FloatArray, ms: FloatArray, ss: FloatArray, my: FloatArray, sy: FloatArray, yy: float
) -> tuple[FloatArray, FloatArray]:
    """Every candidate's least-squares deadband (bounded) and the residual it leaves.

    The response is ``gain * (m - deadband * s)``: for a fixed deadband d the gain's least squares on the
    regressor ``m - d s`` leaves ``yy - (my - d sy)^2 / (mm - 2 d ms + d^2 ss)``; the best d is where the
    two-regressor fit puts it, clipped to the range (the residual is then the clipped d's)."""
    determinant = mm * ss - ms * ms
    gain = np.where(determinant > 1e-12, (my * ss - sy * ms) / np.maximum(determinant, 1e-12), 0.0)
    minus_gd = np.where(determinant > 1e-12, (mm * sy - ms * my) / np.maximum(determinant, 1e-12), 0.0)
    deadband = np.where(gain > 0.0, -minus_gd / np.where(gain > 0.0, gain, 1.0), 0.0)
    deadband = np.clip(deadband, *DEADBAND_RANGE_MPS)
    regressor_mm = np.maximum(mm - 2.0 * deadband * ms + deadband * deadband * ss, 1e-12)
    with_deadband = yy - (my - deadband * sy) ** 2 / regressor_mm
    without = yy - my**2 / np.maximum(mm, 1e-12)
    # A deadband is believed where it explains clearly more than one more parameter explains of noise
    # (a drone without one reads a few mm/s): else the candidate is the gain-only fit it was.
    believed = with_deadband + DEADBAND_EVIDENCE_M2PS2 < without
    return np.where(believed, deadband, 0.0), np.where(believed, with_deadband + DEADBAND_EVIDENCE_M2PS2, without)


def _tilt_acceleration(telemetry: Telemetry) -> FloatArray | None:
    """Horizontal acceleration (right, forward; drone frame) from the reported attitude: g tan(tilt).

    Pitch > 0 is nose up (accelerating forward pitches the nose down), roll > 0 right side down; the
    body axes turn with the yaw (clockwise from above) into the takeoff-heading frame.
    """
    if not (math.isfinite(telemetry.pitch_deg) and math.isfinite(telemetry.roll_deg)):
        return None
    forward = -GRAVITY_MPS2 * math.tan(math.radians(telemetry.pitch_deg))
    right = GRAVITY_MPS2 * math.tan(math.radians(telemetry.roll_deg))
    yaw = math.radians(telemetry.yaw_deg)
    cos_y, sin_y = math.cos(yaw), math.sin(yaw)
    return np.array([right * cos_y + forward * sin_y, forward * cos_y - right * sin_y])


def _toward(current: float, target: float, step: float) -> float:
    return current + float(np.clip(target - current, -step, step))


def _parabola_offset(left: float, middle: float, right: float) -> float:
    """Where a parabola through three equally spaced costs has its minimum, in grid steps from the middle."""
    curvature = left - 2.0 * middle + right
    if curvature <= 1e-15:
        return 0.0
    return float(np.clip(0.5 * (left - right) / curvature, -0.5, 0.5))


class PlantIdentifier:
    """Online identification of (gain, time constant, delay) from commands sent and velocities reported.

    ``command(t_s, command_mps)``: the velocity command sent at ``t_s`` (what the drone will fly,
    after rc rounding), held until the next. ``observe(telemetry)``: a velocity report (ignored
    unless the drone is flying: takeoff and landing are the drone's own manoeuvres).
    ``model``: what to fly with now (bounded, rate-limited); ``identified``: the raw best fit
    (None until the data carry enough excitation). ``worker``: where the fit runs (None: at once,
    on the caller's thread); a fault there freezes the model where it was (``fault`` says why).
    """

    def __init__(self, prior: PlantModel, worker: Worker | None = None) -> None:
        self._worker = worker
        # queued on the tick, fitted on the worker
        self._inbox: list[tuple[float, FloatArray | Vector3] | Telemetry] = []
        self.fault = ""
        self.prior = prior.bounded()
        self.model = self.prior  # what to fly with now (bounded, rate-limited): read at any time, written by the fit
        self._taus_s = np.geomspace(*TIME_CONSTANT_RANGE_S, TIME_CONSTANT_COUNT)
        self._delays_s = np.arange(DELAY_RANGE_S[0] - NEGATIVE_DELAYS_S, DELAY_RANGE_S[1] + 1e-9, DELAY_STEP_S)
        taus, delays = len(self._taus_s), len(self._delays_s)
        # Unit-gain lag states of every time constant at each command's start (the command's own time line):
        # (start, command, its lag, the command's sign, the sign's lag).
        self._segments: deque[tuple[float, FloatArray, FloatArray, FloatArray, FloatArray]] = deque()
        # Forgotten sums per candidate: mm, ms, ss, my, sy, yy (m the unit-gain response, s the sign's lag, the
        # deadband's regressor, y the report; yy one number).
        self._sums: Sums = _no_sums(delays, taus)
        # The same sums with each report read as its truncated cell's middle (``toward_zero``): the bank's
        # residual reads the reports by the rule identified (truncated reports lie half a cell toward 0); a
        # report of 0, whose cell is two wide, is left out there (its middle would read a dead band as lag).
        self._sums_truncated: Sums = _no_sums(delays, taus)
        log_offset = (np.log(self._taus_s) - math.log(self.prior.time_constant_s)) / PRIOR_LOG_TIME_CONSTANT_STD
        delay_offset = (self._delays_s - self.prior.delay_s) / PRIOR_DELAY_STD_S
        # Early, with few reports, the prior keeps the fit from the wild corners the first reports allow.
        self._prior_cost = PRIOR_REPORTS * REPORT_NOISE_M2PS2 * (delay_offset[:, None] ** 2 + log_offset[None, :] ** 2)
        # The last GAIN_WINDOW reports and every candidate's prediction of them (a ring).
        self._kept_m = np.zeros((GAIN_WINDOW, delays, taus, 3))
        self._kept_s = np.zeros((GAIN_WINDOW, delays, taus, 3))
        self._kept_y = np.zeros((GAIN_WINDOW, 3))
        self._kept = 0
        self._last_report_s: float | None = None
        self._last_learnt_s: float | None = None
        self._tilt_seen = False
        self._last_model_s: float | None = None
        # The flown model has reached the identified one (until then, residuals are model error); it is refined from
        # then on, at ``REFINE_RATE`` of the first rates. A plain attribute, like ``identified``: the tick reads it.
        self.settled = False
        # the raw best fit (None until the data carry enough excitation): a plain attribute, read on the tick for free
        self.identified: PlantModel | None = None
        # the share of the reports' squares the latest fit explains (1 - residual / total; None with ``identified``):
        # under ``MIN_EXPLAINED`` the drone answers at no delay the bank tries, and its low gain says nothing
        self.explained: float | None = None
        self.reports_used = 0
        self.reports_withheld = 0  # reports the following guard doubted, not learnt (``withhold``)
        self.rounding_log_factor = 0.0  # log Bayes factor of truncation toward zero over rounding to the nearest (the
        # bank's two maxima and the heights')
        self._heights = HeightEvidence()  # the same factor read off the heights (the takeoff's climb above all)

    @property
    def worker(self) -> Worker | None:
        """Where the fit runs (None: at once, on the caller's thread); the estimator's drift filter reads there too."""
        return self._worker

    @property
    def at_target(self) -> bool:
        """The flown model is the identified one now (not on its way to a refinement): its residuals are
        the drone's, not the model's own movement."""
        target = self.identified
        return target is not None and (self.model is target or self.model == target)

    def command(self, t_s: float, command_mps: FloatArray | Vector3) -> None:
        """The command sent at ``t_s``; hands everything queued since the last one to the fit.

        ``command_mps`` is read by the fit, possibly later on its worker: pass one that does not change
        afterwards (the estimator's are tuples)."""
        self._inbox.append((t_s, command_mps))  # made an array by the fit (``_process``), off the tick
        events, self._inbox = self._inbox, []
        if self._worker is None:
            self._process(events)
        else:
            self._worker.post(self._process_guarded, events)

    def observe(self, telemetry: Telemetry) -> None:
        """A velocity report, queued: the next ``command`` hands it to the fit (the takeoff's only to the rounding
        rule's height evidence: the climb is the drone's own, not a response to commands)."""
        if telemetry.phase is not FlightPhase.FLYING and telemetry.phase is not FlightPhase.TAKING_OFF:
            return
        if self._last_report_s is not None and telemetry.t_s <= self._last_report_s:
            return
        self._last_report_s = telemetry.t_s
        self._inbox.append(telemetry)

    def withhold(self, report_s: float) -> None:
        """The report of telemetry time ``report_s``, still queued, is not learnt: the following guard doubts it
        (off the response the commands should produce, or the drone judged not to follow). A drone that stopped
        following is not a weak one: learning its reports would lower the gain towards it, shrink the response
        it is judged against and have the tracker command harder. Until the model is ``settled`` a report off it
        is the model's error, not the drone's, and is learnt (it is what corrects the model). Call before the
        next ``command`` (the controller does, in the tick that queued the report); a report already handed to
        the fit is learnt."""
        if not self.settled:
            return  # until the model has reached the identified one, its residuals are its own error: learnt
        inbox = self._inbox
        for index in range(len(inbox) - 1, -1, -1):
            event = inbox[index]
            if isinstance(event, Telemetry) and event.t_s == report_s:
                del inbox[index]
                self.reports_withheld += 1
                return

    def _process_guarded(self, events: list[tuple[float, FloatArray | Vector3] | Telemetry]) -> None:
        """On the worker: a fault stops the identification and leaves the flown model where it was."""
        if self.fault:
            return
        try:
            self._process(events)
        except Exception as exc:  # nothing on the worker may reach the loop; the model stays
            self.fault = f"{type(exc).__name__}: {exc}"

    def _process(self, events: list[tuple[float, FloatArray | Vector3] | Telemetry]) -> None:
        for event in events:
            if isinstance(event, Telemetry):  # learnt at once: no command sent at or after it is in it
                self._heights.read(event.t_s, event.height_m, event.velocity_mps[2], event.phase)
                if event.phase is FlightPhase.FLYING:
                    self._learn(event.t_s, np.asarray(event.velocity_mps, dtype=np.float64), _tilt_acceleration(event))
                else:
                    self.advance_model(event.t_s)
                continue
            t_s, command = event
            self._record(t_s, np.array(command, dtype=np.float64))  # a copy: the caller's array may change

    def _record(self, t_s: float, u: FloatArray) -> None:
        if self._segments:
            start_s, last_u, last_w, last_sign, last_sw = self._segments[-1]
            if t_s < start_s or np.array_equal(u, last_u):
                return  # time never goes back; the same command held needs no new segment
            decay = np.exp(-(t_s - start_s) / self._taus_s)[:, None]
            w = last_u + (last_w - last_u) * decay
            sw = last_sign + (last_sw - last_sign) * decay
        else:
            w = np.zeros((len(self._taus_s), 3))
            sw = np.zeros((len(self._taus_s), 3))
        self._segments.append((t_s, u, w, np.sign(u), sw))
        oldest_needed_s = t_s - DELAY_RANGE_S[1] - HISTORY_S
        while len(self._segments) > 2 and self._segments[1][0] < oldest_needed_s:
            self._segments.popleft()

    def responses(self, t_s: float) -> tuple[FloatArray, FloatArray]:
        """Every candidate's unit-gain velocity and acceleration at ``t_s``: (delays, time constants, 3 axes)."""
        velocity, acceleration, _, _ = self._responses(t_s)
        return velocity, acceleration

    def _responses(self, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``responses``, and the same of the commands' signs (the deadband's regressor)."""
        shape = (len(self._delays_s), len(self._taus_s), 3)
        if not self._segments:
            return np.zeros(shape), np.zeros(shape), np.zeros(shape), np.zeros(shape)
        starts = np.fromiter((segment[0] for segment in self._segments), dtype=np.float64, count=len(self._segments))
        effective_s = t_s - self._delays_s
        # A report often falls exactly where a candidate's command starts (ticks and reports share a grid):
        # that command has started then, however the two times happen to round (or the fit would depend
        # on how far from the clock's origin the flight is).
        index = np.searchsorted(starts, effective_s + TIME_TOLERANCE_S, side="right") - 1
        # But a report is read before its own tick's command is sent: that command (and any later) cannot be
        # in it, whatever the delay (at 0 its acceleration's jump would be read into the report).
        sent_before = int(np.searchsorted(starts, t_s - TIME_TOLERANCE_S, side="left")) - 1
        index = np.minimum(index, sent_before)
        started = index >= 0  # before the first command: at rest
        k = np.maximum(index, 0)
        us = np.stack([self._segments[i][1] for i in k])  # (delays, 3)
        ws = np.stack([self._segments[i][2] for i in k])  # (delays, time constants, 3)
        signs = np.stack([self._segments[i][3] for i in k])
        sws = np.stack([self._segments[i][4] for i in k])
        since_s = np.maximum(effective_s - starts[k], 0.0)
        decay = np.exp(-since_s[:, None] / self._taus_s[None, :])[:, :, None]
        velocity = us[:, None, :] + (ws - us[:, None, :]) * decay
        acceleration = (us[:, None, :] - velocity) / self._taus_s[None, :, None]
        sign_velocity = signs[:, None, :] + (sws - signs[:, None, :]) * decay
        sign_acceleration = (signs[:, None, :] - sign_velocity) / self._taus_s[None, :, None]
        mask = started[:, None, None]
        return (np.where(mask, velocity, 0.0), np.where(mask, acceleration, 0.0),
                np.where(mask, sign_velocity, 0.0), np.where(mask, sign_acceleration, 0.0))  # fmt: skip

    def _learn(self, t_s: float, y: FloatArray, tilt_mps2: FloatArray | None) -> None:
        last_s = self._last_learnt_s
        forget = 1.0 if last_s is None else math.exp(-max(t_s - last_s, 0.0) / FORGET_S)
        self._last_learnt_s = t_s
        m, a, sm, sa = self._responses(t_s)
        if np.abs(m).max() < MIN_SPEED_MPS and np.abs(y).max() < 0.1:
            self.advance_model(t_s)
            return  # at rest and reported at rest: nothing to learn, nothing to forget
        if tilt_mps2 is not None and np.abs(tilt_mps2).max() > 0.0:
            self._tilt_seen = True  # a drone that reports its attitude (a backend that does not reports 0)
        lower, upper = cell_ends(y, "toward_zero")
        middle, read = 0.5 * (lower + upper), upper - lower < 1.5 * VELOCITY_STEP_MPS  # (the cell of 0 is not read)
        mm, my, yy = np.sum(m * m, axis=2), np.sum(m * y, axis=2), float(y @ y)
        m_read, s_read = m * read, sm * read
        mm_truncated, my_truncated, yy_truncated = (
            np.sum(m_read * m_read, axis=2),
            np.sum(m_read * middle, axis=2),
            float(middle @ middle),
        )
        ss, ms, sy = np.sum(sm * sm, axis=2), np.sum(m * sm, axis=2), np.sum(sm * y, axis=2)
        ss_truncated, ms_truncated, sy_truncated = (
            np.sum(s_read * s_read, axis=2),
            np.sum(m_read * s_read, axis=2),
            np.sum(s_read * middle, axis=2),
        )
        if self._tilt_seen and tilt_mps2 is not None:
            # A quadrotor accelerates by tilting: the reported attitude measures the horizontal
            # acceleration, and so the onset of a response, which tells lag and delay apart.
            horizontal, sign_horizontal = a[:, :, :2], sa[:, :, :2]
            tilt_mm = ATTITUDE_WEIGHT * np.sum(horizontal * horizontal, axis=2)
            mm, mm_truncated = mm + tilt_mm, mm_truncated + tilt_mm
            tilt_my = ATTITUDE_WEIGHT * np.sum(horizontal * tilt_mps2, axis=2)
            my, my_truncated = my + tilt_my, my_truncated + tilt_my
            tilt_yy = ATTITUDE_WEIGHT * float(tilt_mps2 @ tilt_mps2)
            yy, yy_truncated = yy + tilt_yy, yy_truncated + tilt_yy
            tilt_ss = ATTITUDE_WEIGHT * np.sum(sign_horizontal * sign_horizontal, axis=2)
            ss, ss_truncated = ss + tilt_ss, ss_truncated + tilt_ss
            tilt_ms = ATTITUDE_WEIGHT * np.sum(horizontal * sign_horizontal, axis=2)
            ms, ms_truncated = ms + tilt_ms, ms_truncated + tilt_ms
            tilt_sy = ATTITUDE_WEIGHT * np.sum(sign_horizontal * tilt_mps2, axis=2)
            sy, sy_truncated = sy + tilt_sy, sy_truncated + tilt_sy
        self._sums = _forgotten(self._sums, forget, (mm, ms, ss, my, sy, yy))
        self._sums_truncated = _forgotten(
            self._sums_truncated, forget,
            (mm_truncated, ms_truncated, ss_truncated, my_truncated, sy_truncated, yy_truncated),
        )  # fmt: skip
        slot = self._kept % GAIN_WINDOW
        self._kept_m[slot] = m
        self._kept_s[slot] = sm
        self._kept_y[slot] = y
        self._kept += 1
        self.reports_used += 1
        self.identified = self._best_fit()
        self.advance_model(t_s)

    def _best_fit(self) -> PlantModel | None:
        """The bank's winner and its gain under each rounding rule; truncation toward zero only when the reports'
        log Bayes factor for it (the two rules' maxima, each with its own lag, delay and gain) is strong."""
        nearest = self._fit_by_rule("nearest")
        if nearest is None:
            self.explained = None
            return None
        truncated = self._fit_by_rule("toward_zero")
        bank = 0.0  # the two rules' maxima, each with its own lag, delay and gain (once both have the cells' gain)
        if truncated is not None and truncated[1] is not None and nearest[1] is not None:
            bank = truncated[1] - nearest[1]
        self.rounding_log_factor = bank + self._heights.log_factor
        chosen = truncated if self._believed_rule() == RULES[1] else nearest
        # (None while the truncated bank lacks excitation: the nearest's fit misreads)
        self.explained = None if chosen is None else chosen[2]
        return None if chosen is None else chosen[0]

    def _believed_rule(self) -> str:
        """Truncation toward zero once the reports' log Bayes factor for it (the bank's and the heights') is strong."""
        return RULES[1] if self.rounding_log_factor > ROUNDING_SWITCH_LOG_FACTOR else RULES[0]

    def _fit_by_rule(self, rule: str) -> tuple[PlantModel, float | None, float] | None:
        """The bank's winner with the reports read by ``rule`` and its cell-likelihood gain, with that gain's log
        posterior (None: too few fast reports for the cells' gain) and the share of the reports' squares the winner
        explains; None before the data carry enough excitation."""
        truncated = rule == "toward_zero"
        sums = self._sums_truncated if truncated else self._sums
        sum_mm, sum_ms, sum_ss, sum_my, sum_sy, sum_yy = sums
        prior_weight = math.exp(-self.reports_used / PRIOR_FADE_REPORTS)
        deadbands, residual = _deadband_fits(*sums)
        cost = residual + prior_weight * self._prior_cost
        row, col = np.unravel_index(int(np.argmin(cost)), cost.shape)
        if sum_mm[row, col] < MIN_EXCITATION_M2PS2:
            return None
        delay_s = float(self._delays_s[row])
        if 0 < row < cost.shape[0] - 1:
            delay_s += DELAY_STEP_S * _parabola_offset(cost[row - 1, col], cost[row, col], cost[row + 1, col])
        log_tau = math.log(self._taus_s[col])
        if 0 < col < cost.shape[1] - 1:
            step = math.log(self._taus_s[1] / self._taus_s[0])
            log_tau += step * _parabola_offset(cost[row, col - 1], cost[row, col], cost[row, col + 1])
        deadband = float(deadbands[row, col])
        regressor_mm = sum_mm[row, col] - 2.0 * deadband * sum_ms[row, col] + deadband * deadband * sum_ss[row, col]
        gain = float((sum_my[row, col] - deadband * sum_sy[row, col]) / max(regressor_mm, 1e-12))
        count = min(self._kept, GAIN_WINDOW)
        model = self._kept_m[:count, row, col] - deadband * self._kept_s[:count, row, col]
        value = None
        if np.sum(np.abs(model) >= GAIN_MIN_SPEED_MPS) >= 5:
            gain, value = cell_likelihood_gain(model, self._kept_y[:count], gain, rule)
        deadband = deadband if deadband >= DEADBAND_MIN_MPS else 0.0  # (a drone without one reads a few mm/s)
        fitted = PlantModel(velocity_gain=gain, time_constant_s=math.exp(log_tau), delay_s=delay_s,
                            speed_report_rounding=rule, deadband_mps=deadband).bounded()  # fmt: skip
        # A response the reports do not show yet reads as a weak drone: until they cover what was sent the longest
        # delay the bank allows ago, a late link (a busy Wi-Fi's 0.6-0.9 s) and a weak drone read alike, and the
        # prior's short delay won the first fits with the gain pinned at the bound (0.300); the flown model went
        # there at the first rate, and once it had settled the following guard's doubted reports (the drone's own,
        # off that model) were withheld from the fit that would have corrected it (docs/hil-faults.md). A fit at the
        # bound is believed only once the reports cover that delay (``LONGEST_DELAY_EXCITATION_M2PS2``: about 0.7 s
        # later for a truly weak drone); any other fit at once, as before.
        if fitted.velocity_gain <= GAIN_RANGE[0] and sum_mm[-1, col] < LONGEST_DELAY_EXCITATION_M2PS2:
            return None
        explained = 1.0 - float(residual[row, col]) / sum_yy if sum_yy > 0.0 else 1.0
        return fitted, value, explained

    def advance_model(self, t_s: float) -> None:
        """Move the flown model towards the identified one, no faster than the rate limits.

        Public as the one place the flown model moves, for an instrument to wrap (tools/bench/tracking_split.py pins
        fields of it to the simulator's); only the identifier calls it in flight."""
        dt_s = 0.0 if self._last_model_s is None else max(t_s - self._last_model_s, 0.0)
        self._last_model_s = t_s
        target = self.identified
        if target is None:  # not yet identified: the prior, read by the rule the heights say (the takeoff's)
            self.rounding_log_factor = self._heights.log_factor
            rule = self._believed_rule()
            if rule != self.model.speed_report_rounding:
                self.model = replace(self.model, speed_report_rounding=rule)
            return
        current = self.model
        if target.speed_report_rounding != current.speed_report_rounding or (target.deadband_mps > 0.0) != (
            current.deadband_mps > 0.0
        ):  # the reports read anew, or a deadband found (the gain it hid is higher): the first rates to what they say
            self.settled = False
        scale = REFINE_RATE * dt_s if self.settled else dt_s
        self.model = PlantModel(
            velocity_gain=_toward(current.velocity_gain, target.velocity_gain, GAIN_RATE_PER_S * scale),
            time_constant_s=_toward(current.time_constant_s, target.time_constant_s, TIME_CONSTANT_RATE * scale),
            delay_s=_toward(current.delay_s, target.delay_s, DELAY_RATE * scale),
            speed_report_rounding=target.speed_report_rounding,  # a choice, not a value: taken up at once
            # (not slowed once settled: a deadband is believed only once its evidence is in, often after that)
            deadband_mps=_toward(current.deadband_mps, target.deadband_mps, DEADBAND_RATE_MPS * dt_s),
        ).bounded()
        self.settled = self.settled or self.model == target


def identification_hop(start_m: FloatArray, profile: Profile) -> FlightPlan | None:
    """The excitation the identifier needs before a plan: out and back, ``control.identification_hop_m``
    along every axis towards the middle of the flight volume (short of the walls' margin, as plans keep), each
    leg a ruckig approach (within the approach's share of the limits). It starts and ends at ``start_m`` at rest;
    None when disabled.

    A plan may begin straight at speed from the hover point; without a hop the first second of it
    would be flown on the prior alone (a drone of gain 0.55 and lag 0.45 s then strays 10 cm).
    """
    amplitude_m = profile.control.identification_hop_m
    if amplitude_m <= 0.0:
        return None
    start = np.asarray(start_m, dtype=np.float64)
    low, high = box_bounds(profile.flight_volume, wall_margin_m(profile))
    middle = 0.5 * (low + high)
    towards_middle = np.where(middle >= start, 1.0, -1.0)
    # no further than the walls' margin, as a plan keeps (a small volume, a long hop), nor past the start's side
    reach_low, reach_high = np.minimum(np.minimum(low, middle), start), np.maximum(np.maximum(high, middle), start)
    far_m = np.clip(start + towards_middle * amplitude_m, reach_low, reach_high)
    rate_hz = profile.control.rate_hz
    legs = [approach(a, b, profile.limits, rate_hz) for a, b in ((start, far_m), (far_m, start))]
    out, back = (
        FlightPlan(leg.dt_s, frozen_array(leg.t_s, (-1,)), frozen_array(leg.position_m, (-1, 3)),
                   frozen_array(leg.velocity_mps, (-1, 3)), frozen_array(leg.acceleration_mps2, (-1, 3)))
        for leg in legs
    )  # fmt: skip
    hop = joined(out, back)
    return FlightPlan(hop.dt_s, hop.t_s, hop.position_m, hop.velocity_mps, hop.acceleration_mps2,
                      notes=(f"identification hop: {amplitude_m:g} m out and back on every axis",))  # fmt: skip


def with_identification_hop(plan: FlightPlan, profile: Profile) -> FlightPlan:
    """``plan`` after the identification hop from its first point (``plan`` itself when the hop is disabled).

    The hop is planning (ruckig legs, a joined time grid): the flight loop has it made off the tick.
    """
    hop = identification_hop(plan.position_m[0], profile)
    return plan if hop is None else joined(hop, plan)


def joined(first: FlightPlan, second: FlightPlan) -> FlightPlan:
    """``first`` then ``second`` on one time grid (``first`` ends at rest where ``second`` starts)."""
    head = len(first.t_s) - 1
    count = head + len(second.t_s)
    return FlightPlan(
        dt_s=second.dt_s,
        t_s=frozen_array(np.arange(count, dtype=np.float64) * second.dt_s, (-1,)),
        position_m=frozen_array(np.concatenate([first.position_m[:head], second.position_m]), (-1, 3)),
        velocity_mps=frozen_array(np.concatenate([first.velocity_mps[:head], second.velocity_mps]), (-1, 3)),
        acceleration_mps2=frozen_array(
            np.concatenate([first.acceleration_mps2[:head], second.acceleration_mps2]), (-1, 3)
        ),
        scale=second.scale,
        notes=first.notes + second.notes,
    )
