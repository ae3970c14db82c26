"""The shared 3-D path plot: small PNGs, several paths, arrows, clear refusal of nothing to draw."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.errors import UsageError
from controller.report.plots import path_speed_mps, plot_paths_3d


def test_that_several_paths_with_arrows_make_a_small_png(tmp_path: Path) -> None:
    t_s = np.linspace(0.0, 3.0, 90)
    a = np.column_stack([np.cos(t_s), np.sin(t_s), 0.1 * t_s])
    b = a + 0.05
    out = plot_paths_3d([("planned", t_s, a), ("flown", t_s, b)], tmp_path / "p.png", title="test",
                        normals=(a[::10], np.tile([0.0, 0.0, 1.0], (9, 1))))  # fmt: skip
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.stat().st_size < 150_000


def test_that_speed_is_distance_over_time_per_segment() -> None:
    t_s = np.array([0.0, 1.0, 3.0])
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]])
    assert np.allclose(path_speed_mps(t_s, points), [1.0, 1.0])


def test_that_nothing_to_plot_is_refused(tmp_path: Path) -> None:
    with pytest.raises(UsageError):
        plot_paths_3d([("empty", np.zeros(1), np.zeros((1, 3)))], tmp_path / "p.png")


def test_that_samples_without_a_position_are_left_out(tmp_path: Path) -> None:
    """A path with NaN rows (a real drone's truth) draws its known samples; one with none known is refused."""
    t_s = np.linspace(0.0, 2.0, 40)
    known = np.column_stack([t_s, np.sin(t_s), np.ones_like(t_s)])
    gaps = known.copy()
    gaps[::3] = np.nan
    out = plot_paths_3d([("known", t_s, known), ("gaps", t_s, gaps)], tmp_path / "p.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(UsageError):
        plot_paths_3d([("no truth", t_s, np.full((40, 3), np.nan))], tmp_path / "q.png")


def test_that_each_legend_entry_looks_like_its_speed_coloured_path() -> None:
    """The legend draws a path as the path is drawn, its line style in the speed colours (not one grey line
    matching no path), and the colour bar says that the colour is the speed."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    from controller.report.plots import SPEED_COLOURS, figure_paths_3d

    t_s = np.linspace(0.0, 3.0, 90)
    a = np.column_stack([np.cos(t_s), np.sin(t_s), 0.1 * t_s])
    figure = figure_paths_3d([("planned", t_s, a), ("flown", t_s, a + 0.05)],
                             normals=(a[::10], np.tile([0.0, 0.0, 1.0], (9, 1))))  # fmt: skip
    try:
        figure.canvas.draw()  # colours are mapped from the speeds when drawn
        axes = figure.axes[0]
        paths = [c for c in axes.collections if isinstance(c, LineCollection) and c.get_array() is not None]
        legend = axes.get_legend()
        labels = [text.get_text() for text in legend.get_texts()]
        assert labels == ["planned", "flown", "palm normal"]
        speed_colours = plt.get_cmap(SPEED_COLOURS)(np.linspace(0.0, 1.0, 256))[:, :3]
        for sample in legend.legend_handles[:2]:
            colours = np.asarray(sample.get_colors())[:, :3]
            assert len({tuple(c) for c in colours.round(3)}) > 1  # slow to fast, as the path's own colours
            assert all(np.abs(speed_colours - c).sum(axis=1).min() < 0.02 for c in colours)  # from the speed scale
        assert legend.legend_handles[0].get_linestyle() != legend.legend_handles[1].get_linestyle()
        assert len(paths[1].get_segments()) > len(t_s)  # the second path's dashes, cut along it
        assert "speed" in figure.axes[-1].get_ylabel()  # the colour bar
    finally:
        plt.close(figure)


@pytest.mark.parametrize("samples", [60, 6000])
def test_that_a_dashed_path_shows_its_gaps_however_densely_it_is_sampled(samples: int) -> None:
    """Dashes are laid along the path's length: a path of one short segment per tick is still drawn dashed
    (matplotlib's dashes start again at each segment and would draw it solid), a solid one whole."""
    from controller.report.plots import DASH_PATTERNS, dashed_segments

    t_s = np.linspace(0.0, 2.0 * np.pi, samples)
    circle = np.column_stack([np.cos(t_s), np.sin(t_s), np.zeros_like(t_s)])
    speed = path_speed_mps(t_s, circle)
    length_m = float(np.linalg.norm(np.diff(circle, axis=0), axis=1).sum())

    def drawn_m(style: str) -> float:
        segments, speeds = dashed_segments(circle, speed, style, dash_m=0.1)
        assert len(speeds) == len(segments) and np.allclose(speeds, 1.0, atol=0.01)  # each keeps its speed
        return float(np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1).sum())

    assert drawn_m("-") == pytest.approx(length_m)
    for style, (_, pieces) in DASH_PATTERNS.items():
        share = sum(high - low for low, high in pieces)
        assert drawn_m(style) == pytest.approx(share * length_m, rel=0.05), style


def test_that_the_colour_bar_shows_when_its_top_colour_stands_for_faster_steps_too() -> None:
    """The scale tops out at the 99th percentile of speed: a faster step (a height jump) gets the top colour, and the
    bar says so with its arrow; a path with no such step has a plain bar."""
    import matplotlib.pyplot as plt

    from controller.report.plots import figure_paths_3d

    t_s = np.linspace(0.0, 3.0, 300)
    steady = np.column_stack([t_s, np.zeros_like(t_s), np.ones_like(t_s)])  # 1 m/s throughout
    jumped = steady.copy()
    jumped[150:, 2] += 0.5  # one step of 0.5 m in 0.01 s
    for path, extend in ((steady, "neither"), (jumped, "max")):
        figure = figure_paths_3d([("path", t_s, path)])
        try:
            assert figure.axes[-1].get_ylabel().startswith("line colour")
            assert figure.axes[-1]._colorbar.extend == extend  # the bar its axes draws
        finally:
            plt.close(figure)
