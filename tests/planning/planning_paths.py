"""Camera-frame test paths and the location of the shared seed data for the planning tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from controller.messages import Trajectory, frozen_array
from controller.sim.synthetic_hand import shape_path

SEED_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "trajectories" / "seed-thesis"
SEED_FILES = (
    "10_original.csv",
    "data_trajectory_1_data.csv",
    "data_trajectory_2_data.csv",
    "data_trajectory_3_data.csv",
)


def shape(name: str, duration_s: float = 6.0, size_m: float = 0.25) -> Trajectory:
    t_s, position_m = shape_path(name, duration_s=duration_s, size_m=size_m, rate_hz=30.0)
    return Trajectory(frozen_array(t_s), frozen_array(position_m), frame="camera")


def seed_file(name: str) -> Path:
    path = SEED_DIR / name
    if not path.exists():
        pytest.skip(f"{path} not found (the seed trajectories live in ../shared/data)")
    return path
