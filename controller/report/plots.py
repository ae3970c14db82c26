"""Small 3-D path pictures: paths coloured by speed on one shared scale, told apart by line style (the legend
draws each entry as its path looks), optional arrows (palm normals).

matplotlib's Agg backend only (headless); PNGs at ~100 dpi stay small enough for docs and reports.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from controller.errors import UsageError, output_error, refuse_to_replace_another_kind
from controller.messages import FloatArray

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"  # the first bytes of every PNG file
SPEED_SCALE_PERCENTILE = 99.0  # the speed at the top of the colour scale
LINESTYLES: tuple[Literal["-", "--", ":", "-."], ...] = ("-", "--", ":", "-.")


def check_picture_target(target: Path) -> None:
    """A picture is written over an earlier PNG only, never over a log, a recording or a plan (exit 2)."""
    refuse_to_replace_another_kind(target, PNG_SIGNATURE, "a PNG picture")


def save_figure(figure: Any, out_png: str | Path, dpi: int = 100) -> Path:
    """Write a matplotlib figure to exactly ``out_png`` as PNG (folder made) and close it; UsageError if it cannot."""
    import matplotlib.pyplot as plt

    target = Path(out_png)
    try:
        if target.is_dir():
            raise IsADirectoryError(21, "Is a directory", str(target))
        check_picture_target(target)
        target.parent.mkdir(parents=True, exist_ok=True)
        figure.savefig(target, dpi=dpi, format="png")  # the format given: no ".png" appended to the name
    except OSError as exc:
        raise output_error(target, exc) from None
    finally:
        plt.close(figure)
    return target


def path_speed_mps(t_s: FloatArray, position_m: FloatArray) -> FloatArray:
    """Speed of each segment between consecutive samples (N - 1,)."""
    steps = np.linalg.norm(np.diff(position_m, axis=0), axis=1)
    return np.asarray(steps / np.maximum(np.diff(t_s), 1e-9), dtype=np.float64)


# Where along a path each line style draws, as (period in dash lengths, the "on" pieces as fractions of the
# period): dashes measured along the path itself, so a densely sampled path (one short segment a tick) still
# shows them; matplotlib's own dashes start again at every segment of a collection and read as solid.
DASH_PATTERNS: dict[str, tuple[float, tuple[tuple[float, float], ...]]] = {
    "-": (1.0, ((0.0, 1.0),)),
    "--": (1.0, ((0.0, 0.6),)),
    ":": (0.4, ((0.0, 0.3),)),
    "-.": (1.4, ((0.0, 0.5), (0.68, 0.76))),
}
DASH_LENGTHS_PER_EXTENT = 30.0  # a dash pattern's period is the picture's largest extent over this
SPEED_COLOURS = "viridis"
LEGEND_SAMPLE_SEGMENTS = 4  # a path's legend sample: its line style in this many speed colours, slow to fast
LEGEND_SAMPLE_LENGTH = 4.0  # legend samples this many font sizes long: long enough to show a dash pattern


def dashed_segments(
    position_m: FloatArray, speed_mps: FloatArray, style: str, dash_m: float
) -> tuple[FloatArray, FloatArray]:
    """The path's segments (K, 2, 3) that ``style`` draws, and their speeds (K,), dashed along the path's length.

    Segments are first cut to at most a quarter of the pattern's shortest piece, so every dash and gap shows."""
    period_m, pieces = DASH_PATTERNS[style]
    if pieces == ((0.0, 1.0),):  # solid: every segment as it is
        return np.stack([position_m[:-1], position_m[1:]], axis=1), speed_mps
    period_m *= dash_m
    shortest_m = min(min(high - low for low, high in pieces), 1.0 - sum(high - low for low, high in pieces) or 1.0)
    steps_m = np.linalg.norm(np.diff(position_m, axis=0), axis=1)
    cuts = np.maximum(1, np.ceil(steps_m / (0.25 * shortest_m * period_m))).astype(int)
    fractions = np.concatenate([np.arange(n) / n for n in cuts])
    first = np.repeat(np.arange(len(steps_m)), cuts)
    ends_fraction = fractions + np.concatenate([np.full(n, 1.0 / n) for n in cuts])
    starts = position_m[first] + fractions[:, None] * (position_m[first + 1] - position_m[first])
    ends = position_m[first] + ends_fraction[:, None] * (position_m[first + 1] - position_m[first])
    lengths_m = np.linalg.norm(ends - starts, axis=1)
    middle_m = np.cumsum(lengths_m) - 0.5 * lengths_m
    phase = (middle_m / period_m) % 1.0
    on = np.zeros(len(phase), dtype=bool)
    for low, high in pieces:
        on |= (phase >= low) & (phase < high)
    return np.stack([starts[on], ends[on]], axis=1), speed_mps[first][on]


def speed_line_handler() -> Any:
    """A legend handler drawing a speed-coloured path's entry as the path looks: its line style in the speed
    colours from slow to fast (one colour, as a plain line would have, is none a path has)."""
    from matplotlib.collections import LineCollection
    from matplotlib.legend_handler import HandlerBase

    class SpeedLine(HandlerBase):
        def create_artists(self, legend: Any, orig_handle: Any, xdescent: float, ydescent: float, width: float,
                           height: float, fontsize: float, trans: Any) -> list[Any]:  # fmt: skip
            x = np.linspace(-xdescent, width - xdescent, LEGEND_SAMPLE_SEGMENTS + 1)
            points = np.column_stack([x, np.full_like(x, height / 2.0 - ydescent)])
            sample = LineCollection(
                list(np.stack([points[:-1], points[1:]], axis=1)),  # one (2, 2) array per segment
                cmap=SPEED_COLOURS,
                linestyles=orig_handle.get_linestyle(),
                linewidths=orig_handle.get_linewidth(),
                transform=trans,
            )
            sample.set_array(np.linspace(0.0, 1.0, LEGEND_SAMPLE_SEGMENTS))
            sample.set_clim(0.0, 1.0)
            return [sample]

    return SpeedLine()


def figure_paths_3d(
    paths: Sequence[tuple[str, FloatArray, FloatArray]],
    *,
    title: str = "",
    normals: tuple[FloatArray, FloatArray] | None = None,
    axis_labels: tuple[str, str, str] = ("x (m)", "y (m)", "z (m)"),
    speed_label: str = "speed (m/s)",
) -> Any:
    """Each (label, t_s (N,), position_m (N, 3)) path in 3-D, coloured by speed on one colour bar; the figure.

    Paths are told apart by line style, their legend entries drawn in that style and the speed colours; samples
    with a NaN position are left out; ``normals`` = (positions (M, 3), vectors (M, 3)) draws arrows, e.g. palm
    normals, scaled to a tenth of the largest extent.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    usable = []
    for label, t, p in paths:
        known = np.all(np.isfinite(np.asarray(p, dtype=float)), axis=1)  # a sample without a position is not drawn
        if int(known.sum()) >= 2:
            usable.append((label, np.asarray(t)[known], np.asarray(p)[known]))
    if not usable:
        raise UsageError(
            "nothing to plot: every path has fewer than 2 samples",
            "leave --plot (and --error-plot) out: there is no path to draw",
        )
    speeds = [path_speed_mps(t, p) for _, t, p in usable]
    every = np.concatenate(speeds)
    # The top percent saturates: a few noisy steps (a dead-reckoned height jump) must not wash out the scale.
    top = float(np.percentile(every, SPEED_SCALE_PERCENTILE))
    norm = Normalize(vmin=float(every.min()), vmax=max(top, float(every.min()) + 1e-9))
    figure = plt.figure(figsize=(6.4, 5.0), dpi=100)
    axes = figure.add_subplot(projection="3d")
    handles: list[Any] = []
    handler = speed_line_handler()
    handler_map: dict[Any, Any] = {}
    points = np.vstack([p for _, _, p in usable])
    low, high = points.min(axis=0), points.max(axis=0)
    centre, half = (low + high) / 2.0, max(float((high - low).max()) / 2.0, 1e-3)
    for number, ((label, _, position), speed) in enumerate(zip(usable, speeds, strict=True)):
        style = LINESTYLES[number % len(LINESTYLES)]
        segments, segment_speed = dashed_segments(position, speed, style, 2.0 * half / DASH_LENGTHS_PER_EXTENT)
        collection = Line3DCollection(segments, cmap=SPEED_COLOURS, norm=norm, linewidths=1.6, label=label)
        collection.set_array(segment_speed)
        axes.add_collection3d(collection)
        handles.append(Line2D([0], [0], linestyle=style, linewidth=1.6, label=label))
        handler_map[handles[-1]] = handler
    if normals is not None and len(normals[0]):
        at, vectors = np.asarray(normals[0]), np.asarray(normals[1])
        lengths = np.linalg.norm(vectors, axis=1, keepdims=True)
        unit = vectors / np.where(lengths > 0, lengths, 1.0) * (0.2 * half)
        axes.quiver(at[:, 0], at[:, 1], at[:, 2], unit[:, 0], unit[:, 1], unit[:, 2], color="tab:red", linewidth=0.8)
        handles.append(Line2D([0], [0], color="tab:red", linewidth=0.8, label="palm normal"))
    for setter, middle in zip((axes.set_xlim, axes.set_ylim, axes.set_zlim), centre, strict=True):
        setter(middle - half, middle + half)
    axes.set_xlabel(axis_labels[0])
    axes.set_ylabel(axis_labels[1])
    axes.set_zlabel(axis_labels[2])
    if title:
        axes.set_title(title, fontsize=10)
    axes.legend(handles=handles, handler_map=handler_map, loc="upper left", fontsize=8,
                handlelength=LEGEND_SAMPLE_LENGTH)  # fmt: skip
    saturated = "max" if float(every.max()) > top else "neither"  # the bar's arrow: faster steps drawn as its top
    colourbar = figure.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=SPEED_COLOURS), ax=axes, shrink=0.6, pad=0.1,
                                extend=saturated)  # fmt: skip
    colourbar.set_label(f"line colour: {speed_label}")
    return figure


def plot_paths_3d(
    paths: Sequence[tuple[str, FloatArray, FloatArray]],
    out_png: Path,
    *,
    title: str = "",
    normals: tuple[FloatArray, FloatArray] | None = None,
    axis_labels: tuple[str, str, str] = ("x (m)", "y (m)", "z (m)"),
    speed_label: str = "speed (m/s)",
) -> Path:
    """``figure_paths_3d`` written to ``out_png``; returns it."""
    figure = figure_paths_3d(paths, title=title, normals=normals, axis_labels=axis_labels, speed_label=speed_label)
    return save_figure(figure, out_png)


def plot_errors_vs_time(
    series: Sequence[tuple[str, FloatArray, FloatArray]],
    out_png: Path,
    *,
    title: str = "",
    ylabel: str = "error (cm)",
) -> Path:
    """Draw each (label, t_s (N,), error_m (N,)) as a line of centimetres against time; returns ``out_png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    usable = [(label, np.asarray(t), np.asarray(e)) for label, t, e in series if len(t) >= 2]
    if not usable:
        raise UsageError(
            "nothing to plot: every series has fewer than 2 samples",
            "leave --plot (and --error-plot) out: there is no path to draw",
        )
    figure, axes = plt.subplots(figsize=(6.4, 2.8), dpi=100)
    for number, (label, t_s, error_m) in enumerate(usable):
        axes.plot(t_s, 100.0 * error_m, linestyle=LINESTYLES[number % len(LINESTYLES)], linewidth=1.2, label=label)
    axes.set_xlabel("time (s)")
    axes.set_ylabel(ylabel)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    if title:
        axes.set_title(title, fontsize=10)
    figure.tight_layout()
    return save_figure(figure, out_png)
