"""tick_events.py: a collection or an import that lands inside a tick is counted there, one between ticks is not."""

from __future__ import annotations

import gc
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "tools" / "bench"
if str(BENCH) not in sys.path:
    sys.path.insert(0, str(BENCH))

import tick_events  # noqa: E402  (tools/bench/tick_events.py, beside goals.py)


def test_that_only_collections_overlapping_a_ticks_span_are_inside_it() -> None:
    ticks = [tick_events.TickRecord(1, k, start_s=k * 0.05, end_s=k * 0.05 + 0.001) for k in range(3)]
    between = tick_events.Collection("off-tick", 0, 0.010, 0.012)
    into_the_next = tick_events.Collection("off-tick", 2, 0.049, 0.0505)  # runs on past the next tick's start
    touching = tick_events.Collection("off-tick", 0, 0.0990, 0.1000)  # ends as tick 2 starts: not inside
    found = tick_events.inside([touching, into_the_next, between], ticks)
    assert [(event.generation, tick.index) for event, tick in found] == [(2, 1)]


def test_that_the_recorder_sees_a_collection_and_an_import_on_a_tick_and_not_between(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for name in ("first_use_on_a_tick", "first_use_between_ticks"):
        (tmp_path / f"{name}.py").write_text("VALUE = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    recorder = tick_events.Recorder()
    with tick_events.installed(recorder):
        gc.collect(0)  # before any tick
        recorder.start_tick(0)
        gc.collect(1)
        __import__("first_use_on_a_tick")  # as an import statement in a function the tick calls first
        recorder.end_tick()
        gc.collect(0)  # between ticks
        __import__("first_use_between_ticks")
        recorder.start_tick(1)
        recorder.end_tick()
    found = tick_events.inside(recorder.collections, recorder.ticks)
    assert [(event.generation, tick.index) for event, tick in found] == [(1, 0)]
    assert recorder.imports == {"first_use_on_a_tick": 1}
    assert len(recorder.collections) >= 3 and recorder.ticks[0].cpu_ms > 0.0


def test_that_the_bare_spinner_reports_each_kept_spins_worst_gap() -> None:
    refused, spins, gaps = tick_events.platform_stalls(0.25, 0)  # normal priority: nothing to be refused
    assert refused == "" and 2 <= spins <= 3  # 50 ms spins 50 ms apart
    assert len(gaps) <= spins and gaps == sorted(gaps)  # those kept through without a switch (none on a busy machine)
    assert all(0.0 < gap < tick_events.SPIN_S for gap in gaps)
