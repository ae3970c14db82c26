"""The terminal progress line: drawn only on a terminal, throttled, always finished."""

from __future__ import annotations

import io

import pytest

from controller.report.progress import progress_line, with_progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class Clock:
    def __init__(self, step_s: float) -> None:
        self.now_s = 0.0
        self.step_s = step_s

    def __call__(self) -> float:
        self.now_s += self.step_s
        return self.now_s


def test_that_nothing_is_drawn_when_standard_error_is_not_a_terminal() -> None:
    stream = io.StringIO()
    assert list(with_progress(range(5), 5, "frames", stream, Clock(1.0))) == [0, 1, 2, 3, 4]
    assert stream.getvalue() == ""


def test_that_the_line_counts_up_to_the_total_and_ends_with_a_newline() -> None:
    stream = Terminal()
    assert list(with_progress("abcd", 4, "video.mp4", stream, Clock(0.5))) == ["a", "b", "c", "d"]
    text = stream.getvalue()
    assert text.endswith("\n")
    assert "video.mp4: 1/4 (25%)" in text
    assert text.rstrip().split("\r")[-1].startswith("video.mp4: 4/4 (100%)")


def test_that_redraws_are_throttled_on_fast_work() -> None:
    stream = Terminal()
    list(with_progress(range(1000), 1000, "images", stream, Clock(0.001)))
    assert 1 < stream.getvalue().count("\r") < 20  # ~one redraw per 0.2 s of the 1 s of work, and the last


def test_that_the_line_is_finished_when_the_work_stops_early() -> None:
    stream = Terminal()
    with pytest.raises(RuntimeError):
        for item in with_progress(range(10), 10, "frames", stream, Clock(1.0)):
            if item == 3:
                raise RuntimeError("camera vanished")
    assert stream.getvalue().endswith("\n")
    assert "frames: 3/10" in stream.getvalue()


def test_that_the_line_reads_well_with_and_without_a_total() -> None:
    assert progress_line("a", 30, 120, 3.0) == "a: 30/120 (25%), 10.0/s, 9 s left"
    assert progress_line("webcam:0", 30, None, 3.0) == "webcam:0: 30, 10.0/s"
    assert progress_line("a", 0, 10, 0.0) == "a: 0/10 (0%), 0.0/s"
