"""The speed reports' rounding rule read off the takeoff's climb: the heights against the integrated vertical reports."""

from __future__ import annotations

import numpy as np
import pytest

from controller.messages import FlightPhase, Telemetry
from controller.planning.height_evidence import STRETCH_LOG_FACTOR_CAP, HeightEvidence
from controller.planning.identifier import ROUNDING_SWITCH_LOG_FACTOR, PlantIdentifier, PlantModel


def _takeoff(rounding: str, seed: int, rise_m: float = 0.8, duration_s: float = 3.0) -> list[Telemetry]:
    """A drone's own takeoff (a smooth climb), reported at 10 Hz: the vertical speed with 0.01 m/s of noise in whole
    dm/s by ``rounding``, the height with 5 mm of noise in whole cm; then a second of hover."""
    rng = np.random.default_rng(seed)
    whole = np.round if rounding == "nearest" else np.trunc
    reports = []
    for k in range(1, int(10 * duration_s) + 11):
        t_s = 0.1 * k
        u = min(t_s / duration_s, 1.0)
        height_m = rise_m * u * u * (3.0 - 2.0 * u)
        up_mps = 6.0 * rise_m * u * (1.0 - u) / duration_s
        phase = FlightPhase.TAKING_OFF if t_s < duration_s else FlightPhase.FLYING
        reported = float(whole((up_mps + rng.normal(0.0, 0.01)) * 10.0) / 10.0)
        height = round(100.0 * (height_m + rng.normal(0.0, 0.005))) / 100.0
        reports.append(Telemetry(t_s=t_s, phase=phase, velocity_mps=(0.0, 0.0, reported), height_m=height))
    return reports


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("rounding", ["nearest", "toward_zero"])
def test_that_the_takeoff_s_climb_tells_the_rounding_rule(rounding: str, seed: int) -> None:
    """Truncated reports integrate about 12 cm short of the climb's 0.8 m; rounded ones within a few cm."""
    evidence = HeightEvidence()
    for report in _takeoff(rounding, seed):
        evidence.read(report.t_s, report.height_m, report.velocity_mps[2], report.phase)
    if rounding == "toward_zero":
        assert evidence.log_factor > ROUNDING_SWITCH_LOG_FACTOR
    else:
        assert evidence.log_factor < 0.0


def test_that_a_hover_says_nothing_of_the_rule() -> None:
    evidence = HeightEvidence()
    for k in range(100):
        evidence.read(0.1 * k, 0.8, 0.0, FlightPhase.FLYING)
    assert evidence.log_factor == 0.0


def test_that_one_stretch_says_no_more_than_its_cap() -> None:
    """A 30 cm step in the height (a table under a ToF sensor) in a slow climb says no more than a clean takeoff."""
    evidence = HeightEvidence()
    for k in range(31):
        evidence.read(0.1 * k, 0.8 + 0.02 * k + (0.3 if k > 15 else 0.0), 0.2, FlightPhase.FLYING)
    assert evidence.log_factor == STRETCH_LOG_FACTOR_CAP


@pytest.mark.parametrize("rounding", ["nearest", "toward_zero"])
def test_that_the_flown_model_reads_reports_by_the_takeoff_s_rule_before_any_command_is_fitted(rounding: str) -> None:
    """The identifier reads the takeoff (the drone's own manoeuvre: no fit of gain or lag) for the rule alone, so the
    first plan's reports are read by the right rule from their first (a truncating drone's read as rounded ones
    drove its gain to the bound 0.3 in the family's slowest flights)."""
    identifier = PlantIdentifier(PlantModel(0.78, 0.25, 0.1))
    for report in _takeoff(rounding, 0):
        identifier.observe(report)
    identifier.command(4.0, (0.0, 0.0, 0.0))
    assert identifier.identified is None  # nothing commanded yet: gain, lag and delay stay the prior's
    assert identifier.model.speed_report_rounding == rounding
    assert identifier.model.velocity_gain == 0.78
