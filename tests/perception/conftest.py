"""Shared fixtures of the perception tests: the real data in ../shared/data and the model bundle."""

from __future__ import annotations

from pathlib import Path

import pytest

from controller.errors import HandpilotError
from controller.perception.model import resolve_model_path
from controller.profile import Profile, load_profile
from controller.shared_data import SHARED_DATA, shared_data_missing


@pytest.fixture(scope="session")
def shared_data() -> Path:
    missing = shared_data_missing()
    if missing:
        pytest.skip(missing)
    return SHARED_DATA


@pytest.fixture(scope="session")
def model_path() -> Path:
    try:
        return resolve_model_path(None)
    except HandpilotError as exc:
        pytest.skip(f"no hand landmarker model: {exc} (run `uv run handpilot setup` once)")


@pytest.fixture(scope="session")
def profile() -> Profile:
    return load_profile(environ={})
