"""Camera-frame test paths and the location of the shared seed data for the planning tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.messages import FloatArray, Trajectory, frozen_array
from controller.shared_data import SHARED_DATA, shared_data_missing
from controller.sim.synthetic_hand import shape_path

SEED_DIR = SHARED_DATA / "trajectories" / "seed-thesis"


def shape(name: str, duration_s: float = 6.0, size_m: float = 0.25) -> Trajectory:
    t_s, position_m = shape_path(name, duration_s=duration_s, size_m=size_m, rate_hz=30.0)
    return Trajectory(frozen_array(t_s), frozen_array(position_m), frame="camera")


def seed_file(name: str) -> Path:
    path = SEED_DIR / name
    missing = shared_data_missing(path)
    if missing:
        pytest.skip(missing)
    return path


def circle_from(top: bool, duration_s: float = 6.0, radius_m: float = 0.1) -> Trajectory:
    """A camera-frame circle in the image plane, drawn from its top (the drone starts high) or its bottom."""
    t_s = np.linspace(0.0, duration_s, int(30 * duration_s) + 1)
    angle = 2.0 * np.pi * t_s / duration_s
    side = -1.0 if top else 1.0  # the image y points down: the top is the smallest y
    position = np.column_stack([radius_m * np.sin(angle), side * radius_m * np.cos(angle), 0.6 + 0.0 * t_s])
    return Trajectory(frozen_array(t_s), frozen_array(position), frame="camera")


def distance_to_polyline(points_m: FloatArray, corners_m: FloatArray) -> FloatArray:
    """Each point's distance (N,) to the nearest segment of the polyline through ``corners_m``."""
    start, step = corners_m[:-1], np.diff(corners_m, axis=0)
    offset = points_m[:, None, :] - start[None, :, :]
    along = np.clip(np.sum(offset * step, axis=2) / np.maximum(np.sum(step * step, axis=1), 1e-18), 0.0, 1.0)
    return np.asarray(np.linalg.norm(offset - along[:, :, None] * step[None, :, :], axis=2).min(axis=1))
