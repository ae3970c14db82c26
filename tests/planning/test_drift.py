"""The drift filter: a steady residual learnt from rounded reports, and the past corrected with it."""

from __future__ import annotations

import numpy as np

from controller.planning.drift import DriftFilter


def _reports(drift_mps: float, seconds: float, seed: int = 0) -> tuple[DriftFilter, float]:
    """A drone sweeping its speed across the cells (as a plan does) with a steady drift on the right axis,
    reported in whole dm/s at 10 Hz; returns the filter and the true offset the drift carried it by."""
    rng = np.random.default_rng(seed)
    drift = DriftFilter()
    for k in range(int(seconds * 10)):
        drift.predict(0.1)
        modelled = np.array([0.3 * np.sin(0.7 * k * 0.1), 0.25 * np.cos(0.5 * k * 0.1)])
        truth = modelled + np.array([drift_mps, 0.0]) + rng.normal(0.0, 0.01, 2)
        drift.update(modelled, np.round(truth * 10) / 10, np.array([True, True]))
    return drift, drift_mps * seconds


def test_that_a_steady_drift_is_learnt_from_the_cells_and_carries_the_offset_with_it() -> None:
    """Dm/s cells say little of a few mm/s (docs/planning.md): a third of the drift's 10 cm over 20 s is learnt,
    and it is the offset, the past corrected, that carries most of it."""
    for seed in range(3):
        drift, carried_m = _reports(0.005, 20.0, seed)
        assert 0.0005 < drift.drift_mps[0] < 0.005  # towards the truth, from the cells' edges alone
        assert 0.25 * carried_m < drift.offset_m[0] < carried_m
        assert abs(drift.offset_m[1]) < 0.5 * drift.offset_m[0]  # far less invented on the axis without drift


def test_that_without_drift_the_filter_stays_near_zero() -> None:
    """What the reports' noise makes it invent: 2.3 cm at most over 20 s on these five (seen)."""
    drifts = [_reports(0.0, 20.0, seed)[0].offset_m for seed in range(5)]
    assert max(float(np.abs(d).max()) for d in drifts) < 0.03


def test_that_axes_not_believed_learn_nothing() -> None:
    drift = DriftFilter()
    for _ in range(100):
        drift.predict(0.1)
        drift.update(np.array([0.14, 0.14]), np.array([0.3, 0.3]), np.array([False, True]))
    assert drift.drift_mps[0] == 0.0 and drift.offset_m[0] == 0.0
    assert drift.drift_mps[1] > 0.0
