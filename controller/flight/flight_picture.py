"""The picture of a run, drawn from its flight log: each plan the drone was given and the path it flew.

Drawn after the run (matplotlib never runs beside the 20 Hz loop). The flown path is the
simulator's true position when there is one, else the dead-reckoned estimate the safety guards
used: a real Tello reports velocity, not position, so that is what is known of where it went.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller.flight.statemachine import AIRBORNE_STATES
from controller.messages import FloatArray
from controller.report.plots import plot_paths_3d

FLIGHT_PICTURE_NAME = "flight.png"


@dataclass(frozen=True, slots=True)
class Flight:
    """One stretch of airborne ticks: the plans flown in it and where the drone went, all timed."""

    plans: tuple[tuple[FloatArray, FloatArray], ...]  # (t_s (N,), position_m (N, 3)) per plan, in order
    flown_t_s: FloatArray
    flown_m: FloatArray  # (M, 3) right, forward, up
    flown_is_truth: bool  # the simulator's true position (else the dead-reckoned estimate)

    @property
    def plan_length_m(self) -> float:
        return sum(path_length_m(position_m) for _, position_m in self.plans)

    @property
    def flown_length_m(self) -> float:
        return path_length_m(self.flown_m)


def path_length_m(position_m: FloatArray) -> float:
    """Length of a polyline of (N, 3) positions."""
    return float(np.linalg.norm(np.diff(position_m, axis=0), axis=1).sum()) if len(position_m) > 1 else 0.0


def _positions(records: Sequence[dict[str, Any]], key: str) -> tuple[FloatArray, FloatArray]:
    kept = [r for r in records if r.get(key) is not None]
    return np.array([r["t_s"] for r in kept], dtype=float), np.array([r[key] for r in kept], dtype=float).reshape(-1, 3)


def _runs(records: Sequence[dict[str, Any]], belongs: Callable[[dict[str, Any]], bool]) -> list[list[dict[str, Any]]]:
    """The maximal runs of consecutive records for which ``belongs`` holds."""
    runs: list[list[dict[str, Any]]] = []
    inside = False
    for record in records:
        if belongs(record):
            if not inside:
                runs.append([])
            runs[-1].append(record)
        inside = belongs(record)
    return runs


def flights(records: Sequence[dict[str, Any]]) -> list[Flight]:
    """Every flight in a run's tick records, in order (a flight: consecutive ticks in airborne states)."""
    found = []
    for stretch in _runs(records, lambda r: r["state"] in AIRBORNE_STATES):
        truth = any(r.get("truth_m") is not None for r in stretch)
        plans = tuple(
            _positions(run, "reference_m") for run in _runs(stretch, lambda r: r.get("reference_m") is not None)
        )
        flown_t_s, flown_m = _positions(stretch, "truth_m" if truth else "estimate_m")
        found.append(Flight(plans, flown_t_s, flown_m, truth))
    return found


def draw_flights(records: Sequence[dict[str, Any]], out_png: Path, title: str) -> Path | None:
    """Draw every flight's plan and flown path in the drone frame; None (nothing drawn) if nothing flew."""
    paths: list[tuple[str, FloatArray, FloatArray]] = []
    found = [f for f in flights(records) if len(f.flown_m) >= 2]
    plans = [plan for flight in found for plan in flight.plans if len(plan[0]) >= 2]
    for number, (plan_t_s, plan_m) in enumerate(plans, start=1):
        paths.append((f"plan {number}" if len(plans) > 1 else "plan", plan_t_s, plan_m))
    for number, flight in enumerate(found, start=1):
        flown = "flown (simulator truth)" if flight.flown_is_truth else "flown (dead-reckoned estimate)"
        paths.append((f"{flown} {number}" if len(found) > 1 else flown, flight.flown_t_s, flight.flown_m))
    if not paths:
        return None
    return plot_paths_3d(paths, out_png, title=title, axis_labels=("right (m)", "forward (m)", "up (m)"))
