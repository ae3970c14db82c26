"""tools/setup.py: a step that fails ends setup with a message naming it, never a traceback."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

SETUP = Path(__file__).resolve().parent.parent / "tools" / "setup.py"


def _setup_tool() -> ModuleType:
    spec = importlib.util.spec_from_file_location("setup_tool", SETUP)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_that_a_failed_step_names_itself_and_its_exit_code(tmp_path: Path) -> None:
    step = [sys.executable, "-c", "raise SystemExit(5)"]
    with pytest.raises(SystemExit) as ended:
        _setup_tool()._run(step)
    assert isinstance(ended.value.code, str)
    assert "failed (exit 5)" in ended.value.code and "raise SystemExit(5)" in ended.value.code


def test_that_a_step_whose_program_is_missing_says_so(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as ended:
        _setup_tool()._run([str(tmp_path / "no-such-uv"), "sync"])
    assert isinstance(ended.value.code, str) and "cannot run" in ended.value.code and "no-such-uv" in ended.value.code
