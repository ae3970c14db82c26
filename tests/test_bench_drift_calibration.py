"""The drift calibration instrument: it records what the filter read beside the truth, and leaves the loop as it was."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "tools" / "bench"
if str(BENCH) not in sys.path:
    sys.path.insert(0, str(BENCH))

import drift_calibration  # noqa: E402  (tools/bench/drift_calibration.py, beside goals.py)

from controller.planning import drift_filter, estimator  # noqa: E402
from controller.sim import tello_physics  # noqa: E402


def test_that_a_recorded_flight_holds_each_report_read_with_the_truth_and_restores_the_loop() -> None:
    before = (
        tello_physics.TelloPhysics.state_fields,
        estimator.PositionEstimator.drift_reading,
        drift_filter.DriftFilter.update,
    )
    flight = drift_calibration._recorded_flight("line", 91)
    after = (
        tello_physics.TelloPhysics.state_fields,
        estimator.PositionEstimator.drift_reading,
        drift_filter.DriftFilter.update,
    )
    assert after == before  # the instrument's hooks are gone once the flight is recorded
    rows = flight["rows"]
    assert rows.shape[1] == 13 and len(rows) > 50 and flight["bad"] == 0
    assert np.all(np.diff(rows[:, 0]) >= 0.0)  # read in time order
    assert np.all(rows[:, 11:13] > 0.0)  # a posterior spread on both axes after every report
    assert np.any(rows[:, 7:9] != 0.0)  # the simulator's drift (the default 2 mm/s), not the filter's
    lines = drift_calibration._table(rows, np.full(len(rows), rows[0, 0]), 0.01)[1]
    counts = {line.split(" | ")[0].strip("| "): int(line.split(" | ")[1]) for line in lines if line.startswith("| ")
              and line.split(" | ")[1].isdigit()}  # fmt: skip
    early, late = (
        counts[k] for k in (f"the first {drift_calibration.EARLY_S:g} s", f"after {drift_calibration.EARLY_S:g} s")
    )
    assert early + late == counts["all"] > 0  # the groups by time partition the reports read


def test_that_an_unknown_path_is_named_before_anything_flies(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(sys, "argv", ["drift_calibration.py", "--paths", "zigzag,wiggle"])
    with pytest.raises(SystemExit) as stopped:
        drift_calibration.main()
    assert stopped.value.code == 2
    assert "wiggle" in capsys.readouterr().err


def test_that_the_modelled_speed_s_rate_is_taken_flight_by_flight() -> None:
    """Two flights' reports one after the other, the modelled speed rising 0.1 m/s a second in each (the second from
    0.5 m/s more): the rate is 0.1 at every report, the first flight's last and the second's first too."""
    t_s = np.arange(2.0, 12.0, 0.5)
    first, second = np.zeros((len(t_s), 13)), np.zeros((len(t_s), 13))
    first[:, 0], first[:, 1], first[:, 2] = t_s, 0.1 * t_s, -0.2 * t_s
    second[:, 0], second[:, 1], second[:, 2] = t_s, 0.1 * t_s + 0.5, -0.2 * t_s
    rows = np.concatenate([first, second])
    assert np.allclose(drift_calibration.modelled_rate(rows, 0), 0.1)
    assert np.allclose(drift_calibration.modelled_rate(rows, 1), -0.2)
    across = np.gradient(rows[:, 1], rows[:, 0])  # differenced across the flights, as before
    assert not np.allclose(across, 0.1)
