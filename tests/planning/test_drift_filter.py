"""The drift filter: a Gauss-Markov drift read from whole-dm/s reports, its integral corrected with it."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from planning_paths import shape
from queued_worker import QueuedWorker

from controller.backends.sim import SimBackend
from controller.clock import FakeClock
from controller.flight.daemon import run_daemon
from controller.flight.fly import NoHandFeed
from controller.messages import FlightPhase, Telemetry
from controller.planning.drift_filter import DriftEstimate, DriftFilter, Reading
from controller.planning.estimator import PositionEstimator
from controller.planning.identifier import PlantIdentifier, PlantModel
from controller.planning.planner import make_plan
from controller.profile import Profile, SimProfile
from controller.sim.tello_physics import StateValue, TelloPhysics

STD_MPS, TIME_CONSTANT_S = 0.002, 10.0


def test_that_the_drift_starts_at_rest_and_spreads_as_a_gauss_markov_velocity_from_0() -> None:
    """On the floor before its takeoff the drone has no drift: the filter knows it is 0 there, so the first
    reports cannot teach it one; with flight time its spread grows as s sqrt(1 - exp(-2 t / tau))."""
    drift = DriftFilter(0.0, STD_MPS, TIME_CONSTANT_S)
    assert drift.std_mps() == (0.0, 0.0)
    drift.update((0.046, 0.0), (0.1, 0.0), (0.002, math.inf))  # a report at a cell's edge says 4-6 mm/s ...
    assert drift.drift_mps == (0.0, 0.0)  # ... of a drone that has not yet flown: nothing
    for seconds in (1.0, 3.0, 10.0):
        drift = DriftFilter(0.0, STD_MPS, TIME_CONSTANT_S)
        for k in range(1, round(10 * seconds) + 1):
            drift.advance(0.1 * k)
        expected = STD_MPS * math.sqrt(1.0 - math.exp(-2.0 * seconds / TIME_CONSTANT_S))
        assert drift.std_mps()[0] == pytest.approx(expected, rel=0.1)


def test_that_without_reports_the_drift_relaxes_to_its_prior() -> None:
    """A known drift decays towards 0 at the assumed time constant and spreads back to the prior's std."""
    drift = DriftFilter(0.0, STD_MPS, TIME_CONSTANT_S)
    flown_s = 5.0 * TIME_CONSTANT_S  # long enough for the drift to take any value of its prior
    drift.advance(flown_s)
    for _ in range(200):  # a drift between 4 and 6 mm/s, from reports at a cell's edge
        drift.update((0.046, 0.0), (0.1, 0.0), (0.002, math.inf))
        drift.update((0.044, 0.0), (0.0, 0.0), (0.002, math.inf))
    start_mps = drift.drift_mps[0]
    assert 0.002 < start_mps < 0.006 and drift.std_mps()[0] < 0.001
    drift.advance(flown_s + TIME_CONSTANT_S)
    assert drift.drift_mps[0] == pytest.approx(start_mps * math.exp(-1.0), rel=0.05)
    for k in range(1, 600):
        drift.advance(flown_s + TIME_CONSTANT_S + 0.1 * k)
    assert drift.std_mps()[0] == pytest.approx(STD_MPS, rel=0.05)


def _rounded_flight(drift_mps: float, seed: int) -> tuple[float, float]:
    """A drone sweeping through the cells (0.4 m/s sine) over a steady drift, reported in whole dm/s at 10 Hz
    with 0.01 m/s noise: the rms offset error of the filter and of knowing nothing, over 25 s."""
    rng = np.random.default_rng(seed)
    drift = DriftFilter(0.0, STD_MPS, TIME_CONSTANT_S)
    errors, offsets = [], []
    for k in range(1, 251):
        t_s = 0.1 * k
        modelled = 0.4 * math.sin(2 * math.pi * t_s / 8.0)
        reported = round(10 * (modelled + drift_mps + rng.normal(0.0, 0.01))) / 10
        drift.advance(t_s)
        drift.update((modelled, 0.0), (reported, 0.0), (0.01, math.inf))
        errors.append(drift.offset_m(t_s)[0] - drift_mps * t_s)
        offsets.append(drift_mps * t_s)
    return math.sqrt(float(np.mean(np.square(errors)))), math.sqrt(float(np.mean(np.square(offsets))))


def test_that_a_drift_hidden_in_the_rounding_is_learnt_and_corrects_the_past() -> None:
    """A 4 mm/s drift (2 sigma) never moves a report by itself; where the sweep crosses a cell's edge the
    reports show it a little. Over six noise draws the filter's offset error is well under the unlearnt
    one (not on every draw: the cells say little, docs/planning.md)."""
    learnt, unlearnt = zip(*(_rounded_flight(0.004, seed) for seed in range(6)), strict=True)
    assert float(np.mean(learnt)) < 0.8 * float(np.mean(unlearnt))


def _edge_flight(report_early: bool) -> PositionEstimator:
    """6 s at 0.052 m/s commanded, reported as the next cell up (a drift beyond the edge); the drone is
    identified after 4 s. ``report_early``: the first 4 s are reported too (else their telemetry is lost)."""
    identifier = PlantIdentifier(PlantModel(1.0, 0.1, 0.0))
    estimator = PositionEstimator(np.zeros(3), 0.0, identifier)
    for k in range(1, 61):
        t_s = 0.1 * k
        if k == 41:
            assert estimator.drift.drift_mps == (0.0, 0.0)  # nothing read: the drone is not identified
            identifier.settled = True  # identified (the identifier's own tests cover how it gets there)
        estimator.propagate(t_s, (0.052, 0.0, 0.0))
        if report_early or k > 40:
            report = Telemetry(t_s=t_s, phase=FlightPhase.FLYING, velocity_mps=(0.1, 0.0, 0.0), height_m=0.8)
            estimator.correct(report)
    return estimator


def test_that_reports_before_the_drone_is_identified_are_read_once_it_is() -> None:
    """The filter waits for the identified model, then reads what came before through it (a few per report):
    it learns more of the drift than from the last 2 s alone, and corrects the past with it (the drift's
    integral since the start is in the estimate; the commands alone fly 0.052 m/s x 5.8 s)."""
    every, late = _edge_flight(report_early=True), _edge_flight(report_early=False)
    assert every.drift.drift_mps[0] > 1.2 * late.drift.drift_mps[0] > 0.0
    assert every.position_m[0] > late.position_m[0] + 0.002
    assert every.position_m[0] > 0.052 * 5.8 + 0.015


def test_that_one_long_step_carries_the_offset_as_many_short_ones_do() -> None:
    """A hover of 40 s with nothing to read is one step: the offset a drift learnt afterwards implies for it
    is the Gauss-Markov bridge's (about a time constant's worth), as stepping every 0.1 s gives it."""
    long, short = DriftFilter(0.0, STD_MPS, TIME_CONSTANT_S), DriftFilter(0.0, STD_MPS, TIME_CONSTANT_S)
    long.advance(40.0)
    for k in range(1, 401):
        short.advance(0.1 * k)
    for drift in (long, short):
        for _ in range(50):  # then a drift between 4 and 6 mm/s, from reports at a cell's edge
            drift.update((0.046, 0.0), (0.1, 0.0), (0.002, math.inf))
            drift.update((0.044, 0.0), (0.0, 0.0), (0.002, math.inf))
    assert short.offset_m(40.0)[0] > 0.03  # the drift learnt now was there before: about 10 s of it
    assert long.offset_m(40.0)[0] == pytest.approx(short.offset_m(40.0)[0], rel=0.05)


def test_that_the_filter_reads_on_the_identifier_s_worker_not_on_the_tick() -> None:
    """With a worker (the real clock's), the tick only hands the reports over: the estimate moves once the
    worker has read them, and a filter whose reading fails keeps its estimate and says why."""
    worker = QueuedWorker()
    identifier = PlantIdentifier(PlantModel(1.0, 0.1, 0.0), worker)
    identifier.settled = True  # identified (the identifier's own tests cover how it gets there)
    estimator = PositionEstimator(np.zeros(3), 0.0, identifier)
    for k in range(1, 41):  # 4 s at 0.052 m/s commanded, reported as the next cell up: a drift beyond the edge
        estimator.propagate(0.1 * k, (0.052, 0.0, 0.0))
        estimator.correct(Telemetry(t_s=0.1 * k, phase=FlightPhase.FLYING, velocity_mps=(0.1, 0.0, 0.0), height_m=0.8))
    assert estimator.drift.drift_mps == (0.0, 0.0)  # handed over, not yet read
    worker.run_all()
    assert estimator.drift.drift_mps[0] > 0.002
    learnt = estimator.drift.published
    malformed = [(5.0, (float("nan"),), (0.1, 0.0), (0.01, 0.01))]  # one axis, no rounding rule
    estimator.drift.read_guarded(malformed)  # type: ignore[arg-type]  # malformed on purpose: what the guard is for
    assert estimator.drift.fault and estimator.drift.published == learnt


def _exact_posterior(reads: list[tuple[float, float, float]], end_s: float) -> tuple[float, float]:
    """The drift at ``end_s`` and its integral since 0, as posterior means, computed apart from the filter: the
    drift on 10 ms steps (a fine grid of its Gauss-Markov transition, at rest at 0), every report ``(t_s,
    modelled, reported)`` as its cell's likelihood (noise 0.01 m/s), a forward-backward pass, the integral summed
    step by step (no bridge)."""
    from scipy.stats import norm

    step_s, grid = 0.01, np.linspace(-0.012, 0.012, 193)
    keep = math.exp(-step_s / TIME_CONSTANT_S)
    kernel = norm.pdf((grid[:, None] - keep * grid[None, :]) / (STD_MPS * math.sqrt(1.0 - keep * keep)))
    kernel /= kernel.sum(axis=0, keepdims=True)  # (to, from)
    steps = round(end_s / step_s)
    likelihood = np.ones((steps + 1, grid.size))
    for t_s, modelled, reported in reads:
        mean = modelled + grid
        likelihood[round(t_s / step_s)] *= norm.cdf((reported + 0.05 - mean) / 0.01) - norm.cdf(
            (reported - 0.05 - mean) / 0.01
        )
    forward = np.zeros((steps + 1, grid.size))
    p = np.zeros(grid.size)
    p[grid.size // 2] = 1.0
    for k in range(steps + 1):
        p = (kernel @ p if k else p) * likelihood[k]
        forward[k] = p = p / p.sum()
    backward, integral_m = np.ones(grid.size), 0.0
    for k in range(steps, 0, -1):
        smoothed = forward[k - 1] * (kernel.T @ (backward * likelihood[k]))
        integral_m += step_s * float(smoothed @ grid) / float(smoothed.sum())
        backward = kernel.T @ (backward * likelihood[k])
        backward /= backward.sum()
    return float(forward[steps] @ grid), integral_m


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_that_the_filter_is_the_exact_posterior_and_a_drift_of_0_is_read_off_0_by_the_noise(seed: int) -> None:
    """Rounded reports of a response sweeping through the cells, no drift at all, 0.01 m/s noise (a 2 s gap
    among them): the filter's drift and offset are the exact posterior's, within 0.03 mm/s and 0.03 mm.
    That posterior is not 0: a report near a cell's edge flips with the noise as with a drift, and a flight's
    reports cannot tell the two apart (docs/planning.md: why the filter reads a drift where there is none)."""
    rng = np.random.default_rng(seed)
    drift = DriftFilter(0.0, STD_MPS, TIME_CONSTANT_S)
    reads = []
    for k in [*range(1, 40), *range(60, 151)]:
        t_s = 0.1 * k
        modelled = 0.3 * math.sin(2.0 * math.pi * t_s / 6.0)
        reported = round(10.0 * (modelled + rng.normal(0.0, 0.01))) / 10.0
        drift.read([(t_s, (modelled, 0.0), (reported, 0.0), (0.01, math.inf), "nearest")])
        reads.append((t_s, modelled, reported))
    exact_drift_mps, exact_offset_m = _exact_posterior(reads, 15.0)
    assert abs(exact_drift_mps) > 1e-4 or abs(exact_offset_m) > 1e-3  # read off 0 by the noise alone
    assert drift.drift_mps[0] == pytest.approx(exact_drift_mps, abs=3e-5)
    assert drift.offset_m(15.0)[0] == pytest.approx(exact_offset_m, abs=3e-5)


def test_that_with_the_plant_known_every_report_is_read_against_the_drone_s_true_velocity(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A flight through the daemon's loop on the simulator without drift, the identifier's fit held at the
    simulator's plant: the response the filter reads each report against is the true velocity at the instant
    the report describes (the rc's delay, the tick it was sent at, the 10 Hz state all where the physics has
    them), so what the filter reads off 0 there is the reports' noise, nothing of the timing."""
    sim = SimProfile(drift_mps=0.0)
    plant = PlantModel(sim.velocity_gain, sim.velocity_time_constant_s, sim.command_delay_s)
    fit = PlantIdentifier._best_fit
    monkeypatch.setattr(PlantIdentifier, "_best_fit", lambda self: None if fit(self) is None else plant)
    truth: dict[float, tuple[float, float]] = {}
    sample = TelloPhysics.state_fields

    def sampled(physics: TelloPhysics, t_s: float) -> dict[str, StateValue]:
        fields = sample(physics, t_s)
        _, (right, forward, _) = physics.truth()
        truth[round(t_s, 6)] = (right, forward)
        return fields

    monkeypatch.setattr(TelloPhysics, "state_fields", sampled)
    reads: list[tuple[float, Sequence[float]]] = []
    read = DriftEstimate.read

    def noted(self: DriftEstimate, batch: Sequence[Reading]) -> None:
        reads.extend((r[0], r[1]) for r in batch)
        read(self, batch)

    monkeypatch.setattr(DriftEstimate, "read", noted)
    clock = FakeClock()
    summary = run_daemon(
        Profile(), NoHandFeed(), SimBackend(sim, clock, seed=2), clock, saved_plan=make_plan(shape("zigzag"), Profile())
    )
    assert summary.exit_code == 0, summary.exit_reason
    assert len(reads) > 100
    moving = [(t_s, modelled) for t_s, modelled in reads if max(abs(modelled[0]), abs(modelled[1])) > 0.05]
    assert len(moving) > 50
    for t_s, (right_mps, forward_mps) in reads:
        assert truth[round(t_s, 6)] == pytest.approx((right_mps, forward_mps), abs=1e-9)


@pytest.mark.parametrize("reported_mps", [0.1, -0.1])
def test_that_a_truncated_report_is_read_by_its_own_cell(reported_mps: float) -> None:
    """A speed of 0.148 m/s (or -0.148) truncated toward zero reports 1 dm/s (-1): inside [0.1, 0.2), it says
    nothing of a drift; read as rounded to the nearest it sits past the cell's edge (0.15) and teaches a drift
    toward zero of about its own prior's size, the sign-dependent false drift the rule must not read."""
    modelled = math.copysign(0.148, reported_mps)
    read = {}
    for rule in ("toward_zero", "nearest"):
        drift = DriftFilter(0.0, STD_MPS, TIME_CONSTANT_S)
        for k in range(1, 101):
            drift.advance(0.1 * k)
            drift.update((modelled, 0.0), (reported_mps, 0.0), (0.002, math.inf), rule)
        read[rule] = drift.drift_mps[0]
    assert abs(read["toward_zero"]) < 0.0005
    assert -math.copysign(1.0, reported_mps) * read["nearest"] > 0.001  # toward zero, against the report's sign


def test_that_a_new_rounding_rule_restarts_the_drift_filter() -> None:
    """Reports read by the other rule taught a drift that is theirs: once the identifier reads the reports as
    truncated, the estimator's filter starts again from its prior (and a model that keeps the rule keeps it)."""
    identifier = PlantIdentifier(PlantModel(0.78, 0.25, 0.1))
    estimator = PositionEstimator(np.zeros(3), 0.0, identifier, drift=DriftFilter(0.0, STD_MPS, TIME_CONSTANT_S))
    for k in range(1, 101):  # a speed just past a rounded cell's edge: a drift of a few mm/s
        estimator.drift.advance(0.1 * k)
        estimator.drift.update((0.046, 0.0), (0.1, 0.0), (0.002, math.inf))
    learnt = estimator.drift
    assert learnt.drift_mps[0] > 0.001
    identifier.model = PlantModel(0.8, 0.25, 0.1)  # the same rule: the drift kept
    estimator.observe(10.0, None)
    assert estimator.drift is learnt
    identifier.model = PlantModel(0.8, 0.25, 0.1, speed_report_rounding="toward_zero")
    estimator.observe(10.1, None)
    assert estimator.drift is not learnt
    assert estimator.drift.drift_mps == (0.0, 0.0) and estimator.drift.offset_m(10.1) == (0.0, 0.0)
