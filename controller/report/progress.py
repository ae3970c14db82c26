"""A one-line progress display on the terminal for long offline work (folders of images, videos).

It draws on standard error, and only when that is a terminal, so piped ``--json`` output and logs
stay clean. The line is redrawn at most every ``REDRAW_INTERVAL_S`` and finished with a newline.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TextIO, TypeVar

Item = TypeVar("Item")
REDRAW_INTERVAL_S = 0.2


def progress_line(label: str, done: int, total: int | None, elapsed_s: float) -> str:
    """``label: 120/240 (50%), 11.8/s, 10 s left`` (or without the total when it is not known)."""
    rate_per_s = done / elapsed_s if elapsed_s > 0.0 else 0.0
    if total is None or total <= 0:
        return f"{label}: {done}, {rate_per_s:.1f}/s"
    left = f", {max(total - done, 0) / rate_per_s:.0f} s left" if rate_per_s > 0.0 and done < total else ""
    return f"{label}: {done}/{total} ({100.0 * done / total:.0f}%), {rate_per_s:.1f}/s{left}"


def with_progress(
    items: Iterable[Item],
    total: int | None,
    label: str,
    stream: TextIO | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> Iterator[Item]:
    """Yield ``items`` unchanged, showing how far through them the work is when ``stream`` is a terminal."""
    out = sys.stderr if stream is None else stream
    if not out.isatty():
        yield from items
        return
    start_s = last_draw_s = clock()
    done = 0
    width = 0

    def draw(now_s: float) -> None:
        nonlocal width
        line = progress_line(label, done, total, now_s - start_s)
        out.write("\r" + line.ljust(width))
        out.flush()
        width = len(line)

    try:
        for item in items:
            yield item
            done += 1
            now_s = clock()
            if now_s - last_draw_s >= REDRAW_INTERVAL_S:
                draw(now_s)
                last_draw_s = now_s
    finally:
        draw(clock())
        out.write("\n")
        out.flush()
