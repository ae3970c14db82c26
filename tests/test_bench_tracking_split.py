"""The tracking-error split: its parts partition the error it splits, its oracle pins what it says and no more."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "tools" / "bench"
if str(BENCH) not in sys.path:
    sys.path.insert(0, str(BENCH))

import tracking_split  # noqa: E402  (tools/bench/tracking_split.py, beside goals.py)

from controller.planning import identifier  # noqa: E402
from controller.planning.identifier import PlantIdentifier, PlantModel  # noqa: E402
from controller.profile import Profile  # noqa: E402


def test_that_the_phases_and_the_axes_each_partition_the_flown_error() -> None:
    flight = tracking_split._flight("flown", "line", 91, 0.0)
    squares = flight["squares"]
    assert squares["total"] > 0.0 and flight["ticks"] > 100
    assert squares["hop"] > 0.0 and squares["plan"] > 0.0  # the first plan is flown after its hop
    assert squares["hop"] + squares["plan"] + squares["settle"] == pytest.approx(squares["total"])
    assert squares["x"] + squares["y"] + squares["z"] == pytest.approx(squares["total"])
    assert squares["wobble"] > 0.0  # the line holds speeds mid-cell: the loop aims at a wobble there
    assert flight["rmse_m"] == pytest.approx((squares["total"] / flight["ticks"]) ** 0.5, rel=1e-6)


def test_that_the_drift_s_part_is_the_simulator_s_drift_integral_less_the_filter_s_offset() -> None:
    still = tracking_split._flight("no-filter", "line", 91, 0.0)  # no drift flown, none estimated: the part is 0
    assert still["squares"]["drift"] == 0.0 and still["squares"]["model"] == still["squares"]["estimate"]
    drifted = tracking_split._flight("flown", "line", 91, 0.002)
    assert (drifted["squares"]["drift"] / drifted["ticks"]) ** 0.5 > 1e-3  # over 1 mm rms: the reports left some


def test_that_the_drift_s_truth_is_paired_with_the_tracked_ticks_in_order_and_refused_where_their_times_part() -> None:
    """Rows were matched by sort order, the tracked times used for their count alone: a truth read at a tick not
    tracked (and one tracked tick unread) shifted every row after it unsaid."""
    integrated = {10.0: (0.1, 0.0), 10.05: (0.2, 0.0), 10.1: (0.3, 0.0)}
    offsets = {t: (0.0, 0.0) for t in integrated}
    error = tracking_split._drift_error([0.0, 0.05, 0.1], integrated, offsets)  # the plan started at 10 s
    assert error[:, 0] == pytest.approx([0.1, 0.2, 0.3])
    with pytest.raises(SystemExit, match=r"part at tick 2: read at 10\.100000 s, tracked at 0\.150000 s"):
        tracking_split._drift_error([0.0, 0.05, 0.15], integrated, offsets)


def test_that_chosen_flights_are_read_by_name_and_a_wrong_one_is_named() -> None:
    assert tracking_split._flights("star:71, seed data_trajectory_3:5") == [("star", 71),
                                                                           ("seed data_trajectory_3", 5)]  # fmt: skip
    for wrong in ("star", "stars:71", "star:x"):
        with pytest.raises(argparse.ArgumentTypeError, match="path:seed"):
            tracking_split._flights(wrong)


def _moved(prior: PlantModel) -> PlantModel:
    """The flown model after a report has moved it (the fit's target set by hand: what the pin acts on)."""
    found = PlantIdentifier(prior)
    found.identified = PlantModel(0.9, 0.3, 0.2)
    found.advance_model(0.0)
    found.advance_model(0.1)
    return found.model


def test_that_the_oracle_pins_only_its_fields_and_a_later_flight_flies_the_identifier_again(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(PlantIdentifier, "advance_model", PlantIdentifier.advance_model)  # restored after
    profile = tracking_split._with(Profile(), "sim", velocity_gain=0.6, velocity_time_constant_s=0.4)
    prior = PlantModel(0.78, 0.25, 0.1)
    own = _moved(prior)
    assert own.velocity_gain != prior.velocity_gain and own.time_constant_s != prior.time_constant_s  # it moved
    tracking_split._pin(profile, ("velocity_gain",))
    gain_pinned = _moved(prior)
    assert gain_pinned.velocity_gain == 0.6
    assert (gain_pinned.time_constant_s, gain_pinned.delay_s) == (own.time_constant_s, own.delay_s)
    tracking_split._pin(profile, ("time_constant_s", "delay_s"))  # a worker's next part: not the gain's pin too
    timing_pinned = _moved(prior)
    assert (timing_pinned.velocity_gain, timing_pinned.time_constant_s) == (own.velocity_gain, 0.4)
    tracking_split._pin(profile, ())
    assert _moved(prior) == own
    assert identifier.PlantIdentifier.advance_model is tracking_split._ADVANCE


def test_that_an_unknown_part_is_named_before_anything_flies(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(sys, "argv", ["tracking_split.py", "--parts", "flown,wobbly"])
    with pytest.raises(SystemExit) as stopped:
        tracking_split.main()
    assert stopped.value.code == 2
    assert "wobbly" in capsys.readouterr().err
