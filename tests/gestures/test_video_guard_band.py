"""The gestures bench judges a video frame only away from a stretch boundary (tools/bench/gestures.py)."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from types import ModuleType

import pytest

BENCH = Path(__file__).resolve().parents[2] / "tools" / "bench"


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    sys.path.insert(0, str(BENCH))
    try:
        return importlib.import_module("gestures")
    finally:
        sys.path.remove(str(BENCH))


def test_that_a_frame_in_or_next_to_a_transition_is_not_judged_and_one_inside_a_stretch_is(
    bench: ModuleType, monkeypatch: pytest.MonkeyPatch
) -> None:
    shapes = {"v.mp4": ((0, 9, "open_palm"), (10, 10, "transition"), (11, 30, "fist"), (31, 40, "open_palm"))}
    monkeypatch.setattr(bench, "VIDEO_SHAPES", shapes)
    assert bench.steadily_shown("v.mp4", 10, 0) == "transition"  # never a label of VIDEO_LABELS
    assert [bench.steadily_shown("v.mp4", i, 2) for i in (8, 12, 13, 28, 29)] == [None, None, "fist", "fist", None]
    assert bench.steadily_shown("v.mp4", 5, 2) == "open_palm"
    assert bench.steadily_shown("v.mp4", 39, 2) is None  # the video ends with no hand
    assert bench.steadily_shown("v.mp4", 12, 1) == "fist"  # the band's width decides


def test_that_the_band_is_the_documented_one_or_two_frames_at_the_shared_videos_rate(bench: ModuleType) -> None:
    assert round(bench.BOUNDARY_GUARD_S * 30.0) in (1, 2)
    # Frame 28 of the selfie clip is labelled fist in the scored stretches, yet the hand is still closing there.
    name = "selfie_palm_fist_wave_720x1280_hevc.mp4"
    assert any(first <= 28 <= last and pose == "fist" for first, last, pose in bench.VIDEO_LABELS[name])
    assert bench.steadily_shown(name, 28, round(bench.BOUNDARY_GUARD_S * 30.0)) != "fist"
    assert bench.steadily_shown(name, 32, round(bench.BOUNDARY_GUARD_S * 30.0)) == "fist"
