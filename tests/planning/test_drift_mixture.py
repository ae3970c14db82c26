"""The drift's size learnt in flight: drift filters of different priors weighed by their evidence."""

from __future__ import annotations

import json
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from planning_paths import shape

from controller.backends.sim import SimBackend
from controller.clock import FakeClock
from controller.errors import ProfileError
from controller.flight.daemon import run_daemon
from controller.flight.fly import NoHandFeed
from controller.messages import FlightPlan
from controller.planning.drift_filter import DriftFilter, Reading
from controller.planning.drift_mixture import DriftMixture, flight_drift, size_prior
from controller.planning.estimator import flight_estimator
from controller.planning.planner import make_plan
from controller.profile import ControlProfile, Profile, SimProfile, load_profile

# The drift's size learnt (docs/planning.md): 0.25-8 mm/s under an exponential prior of mean 1 mm/s, x 3, 10, 30 s
LEARNT = ControlProfile(
    drift_std_mps=0.001, drift_std_sizes_mps=(0.00025, 0.0005, 0.001, 0.002, 0.004, 0.008),
    drift_time_constant_factors=(0.3, 1.0, 3.0),
)  # fmt: skip
SIZES_MPS, FACTORS = LEARNT.drift_std_sizes_mps, LEARNT.drift_time_constant_factors
PRIOR_MEAN_MPS, TIME_CONSTANT_S = LEARNT.drift_std_mps, LEARNT.drift_time_constant_s
STD_MPS = ControlProfile().drift_std_mps  # the default: one filter of this std


@cache
def _plan() -> FlightPlan:
    return make_plan(shape("spiral"), Profile())


def _reports(drift_std_mps: float, seed: int, seconds: float = 60.0) -> list[Reading]:
    """A drone sweeping through the cells on both axes over a Gauss-Markov drift of ``drift_std_mps`` (10 s),
    reported in whole dm/s at 10 Hz with 0.01 m/s noise: the readings a filter is handed."""
    rng = np.random.default_rng(seed)
    keep, drift = math.exp(-0.1 / TIME_CONSTANT_S), np.zeros(2)
    readings: list[Reading] = []
    for k in range(1, round(10 * seconds) + 1):
        t_s = 0.1 * k
        drift = keep * drift + drift_std_mps * math.sqrt(1.0 - keep * keep) * rng.normal(size=2)
        modelled = (0.4 * math.sin(2.0 * math.pi * t_s / 8.0), 0.3 * math.cos(2.0 * math.pi * t_s / 6.0))
        reported = tuple(round(10.0 * (modelled[a] + drift[a] + rng.normal(0.0, 0.01))) / 10.0 for a in range(2))
        readings.append((t_s, modelled, reported, (0.01, 0.01), "nearest"))
    return readings


def test_that_one_hypothesis_is_the_one_filter_exactly() -> None:
    """A mixture of one prior publishes what that prior's filter publishes, to the bit, report by report (and
    so do the profile's estimate with one size and the default profile's): the mixture adds nothing where there is
    nothing to weigh."""
    single = DriftFilter(0.0, STD_MPS, TIME_CONSTANT_S)
    mixture = DriftMixture(0.0, [(STD_MPS, TIME_CONSTANT_S)])
    sized = flight_drift(0.0, 0.003, TIME_CONSTANT_S, (STD_MPS,), (1.0,))
    default = flight_estimator(Profile(), np.zeros(3), 0.0).drift
    for reading in _reports(0.004, seed=1, seconds=20.0):
        for drift in (single, mixture, sized, default):
            drift.read([reading])
        assert mixture.published == single.published == sized.published == default.published
    assert mixture.weights == (1.0,) and mixture.std_mps() == pytest.approx(single.std_mps(), abs=1e-12)
    assert single.drift_mps != (0.0, 0.0)  # (it read something)


@pytest.mark.parametrize("drift_std_mps", [0.001, 0.006])
def test_that_the_weights_move_to_the_drift_s_own_size(drift_std_mps: float) -> None:
    """Over a minute of reports the weights of sizes equally likely before leave the sizes far from the drift's: a
    drift of 1 mm/s puts the weight on 2 mm/s and under, one of 6 mm/s on 4 mm/s and over (six draws, each)."""
    believed, small = [], []
    for seed in range(6):
        mixture = DriftMixture(0.0, [(size, TIME_CONSTANT_S) for size in SIZES_MPS])
        mixture.read(_reports(drift_std_mps, seed))
        assert sum(mixture.weights) == pytest.approx(1.0)
        small.append(sum(w for (size, _), w in zip(mixture.hypotheses, mixture.weights, strict=True) if size <= 0.002))
        believed.append(mixture.believed_std_mps)
    equal = sum(size <= 0.002 for size in SIZES_MPS) / len(SIZES_MPS)  # the small sizes' share before
    if drift_std_mps < 0.002:
        assert min(small) > equal and float(np.mean(small)) > 0.9
        assert float(np.mean(believed)) < 0.0015
    else:
        assert max(small) < 0.05 < 1.0 - equal
        assert min(believed) > 0.004


def test_that_the_flight_s_prior_weighs_every_size_with_every_correlation_time() -> None:
    """The profile's estimate: one hypothesis per size and correlation time, the sizes by ``size_prior``, the times
    equally likely; what a minute of a 6 mm/s drift says moves it from its prior mean to the large sizes."""
    mixture = flight_drift(0.0, PRIOR_MEAN_MPS, TIME_CONSTANT_S, SIZES_MPS, FACTORS)
    assert len(mixture.hypotheses) == len(SIZES_MPS) * len(FACTORS)
    assert {tau for _, tau in mixture.hypotheses} == {f * TIME_CONSTANT_S for f in FACTORS}
    by_size = {size: sum(w for (s, _), w in zip(mixture.hypotheses, mixture.weights, strict=True) if s == size)
               for size in SIZES_MPS}  # fmt: skip
    assert list(by_size.values()) == pytest.approx(size_prior(PRIOR_MEAN_MPS, SIZES_MPS))
    before = mixture.believed_std_mps
    mixture.read(_reports(0.006, seed=4))
    assert before < 0.0015 and mixture.believed_std_mps > 0.004


def test_that_the_size_prior_is_an_exponential_prior_s_mass_per_size() -> None:
    """Each size holds the exponential prior's mass of the stds nearest it in log: the masses sum to 1, and the
    mean the sizes stand for is near the prior's (the last size takes the tail above it)."""
    mass = size_prior(PRIOR_MEAN_MPS, SIZES_MPS)
    assert sum(mass) == pytest.approx(1.0)
    assert mass[0] == pytest.approx(1.0 - math.exp(-math.sqrt(SIZES_MPS[0] * SIZES_MPS[1]) / PRIOR_MEAN_MPS))
    mean_mps = sum(w * size for w, size in zip(mass, SIZES_MPS, strict=True))
    assert mean_mps == pytest.approx(PRIOR_MEAN_MPS, rel=0.3)
    assert size_prior(PRIOR_MEAN_MPS, SIZES_MPS[::-1]) == pytest.approx(mass[::-1])  # by size, not by position


def test_that_no_prior_mean_estimates_no_drift_and_a_restart_forgets_the_weights() -> None:
    """``control.drift_std_mps`` 0 reads nothing (the bench's 'estimate off'); a restarted mixture starts
    from its prior weights again, a new object (a batch still being read goes to the old one)."""
    off = flight_estimator(
        Profile().model_copy(update={"control": ControlProfile(drift_std_mps=0.0)}), np.zeros(3), 0.0
    ).drift
    learnt = flight_drift(0.0, PRIOR_MEAN_MPS, TIME_CONSTANT_S, SIZES_MPS, FACTORS)
    for reading in _reports(0.006, seed=2):
        off.read([reading])
        learnt.read([reading])
    assert off.published[1:] == (0.0, 0.0, 0.0, 0.0) and off.believed_std_mps == 0.0
    again = learnt.restarted(60.0)
    assert again is not learnt and again.published == (60.0, 0.0, 0.0, 0.0, 0.0)
    assert again.weights == pytest.approx(
        flight_drift(0.0, PRIOR_MEAN_MPS, TIME_CONSTANT_S, SIZES_MPS, FACTORS).weights
    )
    assert again.weights != learnt.weights


@pytest.mark.parametrize(
    ("key", "values", "complaint"),
    [
        ("drift_std_sizes_mps", (0.002, 0.002), "drift_std_sizes_mps .* names a value twice"),
        ("drift_std_sizes_mps", (0.0, 0.002), "greater than 0"),
        ("drift_time_constant_factors", (0.01,), "greater than or equal to 0.1"),
        ("drift_time_constant_factors", (), "too few values"),
    ],
)
def test_that_a_bad_set_of_hypotheses_is_refused_by_name(key: str, values: tuple[float, ...], complaint: str) -> None:
    """The profile refuses a size or factor named twice, out of range, or no correlation time at all, saying which."""
    with pytest.raises(ProfileError, match=complaint) as refused:
        load_profile(environ={f"HANDPILOT_CONTROL__{key.upper()}": json.dumps(list(values))})
    assert key in str(refused.value)


def test_that_the_flight_log_and_the_summary_say_what_size_of_drift_the_estimate_believes(tmp_path: Path) -> None:
    """``identified.drift_std_mps`` (added): on every flight-log line of the plan, and in the summary, the
    posterior mean std, which a steady 6 mm/s drift raises above the prior's and a drone without drift does not."""
    believed = {}
    for bias_mps in (0.0, 0.006):
        clock, sim = FakeClock(), SimProfile(drift_mps=0.0, drift_bias_mps=bias_mps)
        summary = run_daemon(
            Profile().model_copy(update={"control": LEARNT}),
            NoHandFeed(),
            SimBackend(sim, clock, seed=3),
            clock,
            saved_plan=_plan(),
            log_dir=tmp_path / str(bias_mps),
        )
        assert summary.exit_code == 0 and summary.identified is not None and summary.flight_log
        lines = [json.loads(line) for line in Path(summary.flight_log).read_text().splitlines()]
        flown = [line["identified"]["drift_std_mps"] for line in lines if line.get("identified")]
        assert flown and flown[-1] == summary.identified["drift_std_mps"]
        believed_mps = summary.identified["drift_std_mps"]
        assert isinstance(believed_mps, float)
        believed[bias_mps] = believed_mps
    prior_mps = flight_drift(0.0, PRIOR_MEAN_MPS, TIME_CONSTANT_S, SIZES_MPS, FACTORS).believed_std_mps
    assert believed[0.006] > 2.0 * prior_mps and believed[0.0] < 1.5 * prior_mps
