"""PLAN.json files round-trip and bad ones fail with a clear message."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from planning_paths import shape

from controller.errors import UsageError
from controller.planning.plan_io import load_plan, plan_to_json, save_plan
from controller.planning.planner import make_plan
from controller.profile import Profile


def test_that_a_plan_round_trips_through_its_file(tmp_path: Path) -> None:
    plan = make_plan(shape("star"), Profile())
    save_plan(tmp_path / "plan.json", plan)
    again = load_plan(tmp_path / "plan.json")
    assert again.dt_s == plan.dt_s and again.notes == plan.notes and again.scale == pytest.approx(plan.scale)
    for name in ("t_s", "position_m", "velocity_mps", "acceleration_mps2"):
        assert np.allclose(getattr(again, name), getattr(plan, name), atol=1e-6)


def test_that_a_missing_or_foreign_file_is_a_usage_error(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="not found"):
        load_plan(tmp_path / "missing.json")
    (tmp_path / "other.json").write_text('{"format": "handpilot-trajectory"}')
    with pytest.raises(UsageError, match="not a handpilot flight plan: it is a handpilot-trajectory file"):
        load_plan(tmp_path / "other.json")  # the step before: the hint says how to make the plan from it
    (tmp_path / "mission.plan").write_text('{"fileType": "Plan", "groundStation": "QGroundControl", "version": 1}')
    with pytest.raises(UsageError, match="a file of another tool"):
        load_plan(tmp_path / "mission.plan")


def test_that_unevenly_spaced_samples_are_refused(tmp_path: Path) -> None:
    data = plan_to_json(make_plan(shape("line"), Profile()))
    data["t_s"][3] += 0.02
    (tmp_path / "plan.json").write_text(json.dumps(data))
    with pytest.raises(UsageError, match="dt_s"):
        load_plan(tmp_path / "plan.json")
