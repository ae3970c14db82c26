"""A profile whose drift-sensing wobble a hover could never fly within its limits is refused, not silently kept."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.errors import ProfileError
from controller.messages import FlightPlan, frozen_array
from controller.planning.excitation import excitation_amplitude_mps
from controller.planning.excitation_reach import check_excitation, excitation_problem, working_frequencies_hz
from controller.profile import REPO_CONFIG_DIR, ControlProfile, LimitsProfile, Profile, load_profile

HALF_CELL_MPS = 0.05  # the reports' dm/s cell's half width: a hover's distance to the edge


def at_hz(excitation_hz: float, limits: LimitsProfile | None = None) -> Profile:
    """The default profile with the wobble at ``excitation_hz`` (and ``limits``)."""
    update: dict[str, object] = {"control": ControlProfile(excitation_hz=excitation_hz)}
    if limits is not None:
        update["limits"] = limits
    return Profile().model_copy(update=update)


def hover(seconds: float = 12.0, dt_s: float = 0.05) -> FlightPlan:
    """A plan holding still at the takeoff point."""
    t_s = np.arange(round(seconds / dt_s) + 1) * dt_s
    position = np.tile([0.0, 0.0, 0.8], (len(t_s), 1))
    return FlightPlan(dt_s, frozen_array(t_s), frozen_array(position), frozen_array(0 * position),
                      frozen_array(0 * position))  # fmt: skip


@pytest.mark.parametrize(("excitation_hz", "refused"), [(2.0, True), (0.15, True), (1.0, False)])
def test_that_a_wobble_a_hover_cannot_fly_is_refused_naming_the_key_the_limit_and_what_works(
    excitation_hz: float, refused: bool
) -> None:
    profile = at_hz(excitation_hz)
    problem = excitation_problem(profile)
    flown = bool(excitation_amplitude_mps(hover(), profile).max() >= HALF_CELL_MPS)
    assert flown is not refused  # the check says what excitation.py does at a hover
    if not refused:
        assert problem is None
        return
    assert problem is not None
    assert f"control.excitation_hz {excitation_hz:g}" in problem and "limits.max_jerk_mps3 4" in problem
    low_hz, high_hz = (float(part) for part in problem.split("between ")[1].split(" Hz")[0].split(" and "))
    assert low_hz < 1.0 < high_hz and not low_hz <= excitation_hz <= high_hz
    assert "control.excitation_max_mps: 0" in problem
    with pytest.raises(ProfileError, match=r"p\.yaml: control\.excitation_hz"):
        check_excitation(profile, "p.yaml")


def test_that_the_frequencies_offered_are_the_ones_a_hover_flies() -> None:
    """Each end of the range it offers flies a hover's wobble to the edge; just past either end none is flown."""
    working = working_frequencies_hz(Profile().limits, Profile().control)
    assert working == pytest.approx(np.arange(working[0], working[-1] + 1e-9, 0.01))  # one range, no gaps
    for excitation_hz, flown in ((working[0], True), (working[-1], True), (working[0] - 0.01, False),
                                 (working[-1] + 0.01, False)):  # fmt: skip
        amplitude = excitation_amplitude_mps(hover(), at_hz(excitation_hz)).max()
        assert bool(amplitude >= HALF_CELL_MPS) is flown, excitation_hz


def test_that_no_wobble_is_no_problem_and_limits_that_allow_none_say_so() -> None:
    tight = LimitsProfile(max_jerk_mps3=(2.0, 2.0, 1.5))
    assert "no frequency up to 5 Hz" in (excitation_problem(at_hz(1.0, tight)) or "")
    off = at_hz(2.0).model_copy(update={"control": ControlProfile(excitation_hz=2.0, excitation_max_mps=0.0)})
    assert excitation_problem(off) is None


def test_that_every_shipped_profile_passes() -> None:
    for path in sorted(REPO_CONFIG_DIR.glob("*.yaml")):
        assert excitation_problem(load_profile(path)) is None, path


def test_that_profile_check_refuses_it_with_exit_2_and_the_message(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    profile = tmp_path / "p.yaml"
    profile.write_text("control:\n  excitation_hz: 2.0\n", encoding="utf-8")
    capfd.readouterr()
    assert main(["profile", "check", str(profile)]) == 2
    err = capfd.readouterr().err
    assert f"{profile}: control.excitation_hz 2: a hover's drift-sensing wobble cannot reach" in err
    assert "Traceback" not in err and "hint:" in err
