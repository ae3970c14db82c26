"""The headless browser's profile is deleted on close even while Chromium's helpers still write into it."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from controller.view import chromium
from controller.view.chromium import Chromium


def test_that_a_profile_still_being_written_is_removed_after_a_retry(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(chromium, "PROFILE_REMOVAL_PAUSE_S", 0.0)
    profile = tempfile.TemporaryDirectory(dir=tmp_path)
    (Path(profile.name) / "Default").mkdir()
    failures = [OSError(39, "Directory not empty"), OSError(39, "Directory not empty")]
    really_clean = profile.cleanup

    def cleanup_while_helpers_write() -> None:
        if failures:
            raise failures.pop()
        really_clean()

    profile.cleanup = cleanup_while_helpers_write  # type: ignore[method-assign]  # this profile's own, failing twice
    browser = Chromium.__new__(Chromium)  # the profile's removal alone: no browser is started
    browser._profile = profile
    browser._remove_profile()
    assert not failures and not Path(profile.name).exists()
