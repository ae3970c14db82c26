"""The run's picture: flights cut from the tick records, plan and flown path, truth or estimate."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controller.report.flight_picture import draw_flights, flights


def _record(t_s: float, state: str, reference: Any = None, estimate: Any = None, truth: Any = None) -> dict[str, Any]:
    return {"t_s": t_s, "state": state, "reference_m": reference, "estimate_m": estimate, "truth_m": truth}


def _run(with_truth: bool) -> list[dict[str, Any]]:
    records = [_record(0.0, "idle"), _record(0.05, "confirm")]
    for k in range(10):  # flight 1: a plan flown along x
        position = [0.1 * k, 0.0, 1.0]
        records.append(_record(0.1 + 0.05 * k, "executing", position, position, position if with_truth else None))
    records.append(_record(0.7, "landing", None, [0.9, 0.0, 0.5], [0.9, 0.0, 0.5] if with_truth else None))
    records.append(_record(0.75, "idle"))
    for k in range(4):  # flight 2: jogging only, no plan
        position = [0.0, 0.0, 0.2 * k]
        records.append(_record(1.0 + 0.05 * k, "hover", None, position, position if with_truth else None))
    return records


def test_that_each_airborne_stretch_is_one_flight_with_its_plan() -> None:
    first, second = flights(_run(with_truth=True))
    assert first.flown_is_truth and [len(t) for t, _ in first.plans] == [10] and len(first.flown_m) == 11
    assert np.isclose(first.plan_length_m, 0.9) and first.flown_length_m > first.plan_length_m
    assert second.plans == () and np.isclose(second.flown_length_m, 0.6)


def test_that_two_plans_flown_in_one_flight_stay_two_plans() -> None:
    hover_then_second_plan = [_record(2.0 + 0.05 * k, "hover", None, [0.9, 0.0, 1.0]) for k in range(3)] + [
        _record(2.2 + 0.05 * k, "executing", [0.9, 0.1 * k, 1.0], [0.9, 0.1 * k, 1.0]) for k in range(5)
    ]
    records = _run(with_truth=False)[:12] + hover_then_second_plan
    (flight,) = flights(records[2:])
    assert [len(t) for t, _ in flight.plans] == [10, 5]
    assert np.isclose(flight.plan_length_m, 0.9 + 0.4)


def test_that_a_real_drone_is_drawn_from_the_estimate() -> None:
    first, _ = flights(_run(with_truth=False))
    assert not first.flown_is_truth and len(first.flown_m) == 11


def test_that_a_picture_is_drawn_only_when_something_flew(tmp_path: Path) -> None:
    assert draw_flights([_record(0.0, "idle"), _record(0.05, "detecting")], tmp_path / "none.png", "t") is None
    assert not (tmp_path / "none.png").exists()
    drawn = draw_flights(_run(with_truth=True), tmp_path / "flight.png", "t")
    assert drawn == tmp_path / "flight.png" and drawn.read_bytes().startswith(b"\x89PNG")


def test_that_the_plan_s_legend_sample_is_long_enough_to_show_its_dashes() -> None:
    """A legend sample shorter than one dash and its gap draws the dashed plan as a solid line."""
    import matplotlib.pyplot as plt

    from controller.report.flight_figures import PLAN_STYLE, figure_3d, figure_projections
    from controller.report.flight_picture import traces

    found = traces(_run(with_truth=True))
    on_pt, off_pt = PLAN_STYLE["linestyle"][1]
    dash_and_gap_pt = (on_pt + off_pt) * PLAN_STYLE["linewidth"]  # matplotlib scales dashes by the line width
    for figure in (figure_3d(found, None, "t"), figure_projections(found, None)):
        try:
            legend = figure.legends[0] if figure.legends else figure.axes[0].get_legend()
            sample_pt = legend.handlelength * legend.prop.get_size_in_points()
            assert sample_pt >= dash_and_gap_pt + on_pt * PLAN_STYLE["linewidth"], (sample_pt, dash_and_gap_pt)
        finally:
            plt.close(figure)


def test_that_a_long_failsafe_reason_leaves_each_view_the_size_of_the_volume() -> None:
    """A double Ctrl-C's reason ("second interrupt: emergency stop; interrupt: exiting once landed") was laid out
    as part of its pane: the pane shrank to a sliver and, drawn to equal scale, spanned 32 m for a 2 m volume."""
    import matplotlib.pyplot as plt

    from controller.report.flight_events import FlightEvent
    from controller.report.flight_figures import Traces, Volume, figure_projections

    volume = Volume(np.array([-1.0, -1.0, 0.5]), np.array([1.0, 1.0, 2.0]), 0.1)
    reason = "second interrupt: emergency stop; interrupt: exiting once landed"
    flown = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.22]])
    found = Traces((), flown, None, (FlightEvent("failsafe", 1.0, (0.0, 0.0, 0.22), reason),))
    figure = figure_projections(found, volume)
    try:
        figure.canvas.draw()
        spans_m = [max(np.ptp(axes.get_xlim()), np.ptp(axes.get_ylim())) for axes in figure.axes]
        texts = [t.get_text() for axes in figure.axes for t in axes.texts]
    finally:
        plt.close(figure)
    assert all(span_m < 3.0 for span_m in spans_m), spans_m  # the volume and the takeoff point: 2 m x 2 m
    assert all(reason.replace(" ", "") in text.replace("\n", "").replace(" ", "") for text in texts) and texts
