"""A profile whose drift-sensing wobble a hover could never fly within its limits is refused, not silently kept."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.errors import ProfileError
from controller.messages import FlightPlan, frozen_array
from controller.planning.excitation import excitation_amplitude_mps
from controller.planning.excitation_reach import (
    check_excitation,
    excitation_problem,
    working_frequencies_hz,
    working_rates_hz,
)
from controller.profile import REPO_CONFIG_DIR, ControlProfile, LimitsProfile, Profile, load_profile

HALF_CELL_MPS = 0.05  # the reports' dm/s cell's half width: a hover's distance to the edge


def at_hz(excitation_hz: float, limits: LimitsProfile | None = None, **control: float) -> Profile:
    """The default profile with the wobble at ``excitation_hz`` (and ``limits``, and the other ``control`` keys)."""
    update: dict[str, object] = {"control": ControlProfile.model_validate({"excitation_hz": excitation_hz, **control})}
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
    found = excitation_problem(profile)
    problem = None if found is None else found.why
    flown = bool(excitation_amplitude_mps(hover(), profile).max() >= HALF_CELL_MPS)
    assert flown is not refused  # the check says what excitation.py does at a hover
    if not refused:
        assert problem is None
        return
    assert problem is not None and found is not None and found.key == "control.excitation_hz"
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
    problem = excitation_problem(at_hz(1.0, tight))
    assert problem is not None and "no frequency up to 5 Hz" in problem.why
    off = at_hz(2.0).model_copy(update={"control": ControlProfile(excitation_hz=2.0, excitation_max_mps=0.0)})
    assert excitation_problem(off) is None


def test_that_every_shipped_profile_passes() -> None:
    for path in sorted(REPO_CONFIG_DIR.glob("*.yaml")):
        assert excitation_problem(load_profile(path)) is None, path


def test_that_profile_check_refuses_it_with_exit_2_and_the_message(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    for setting, words in (
        ("excitation_hz: 2.0", "control.excitation_hz 2: a hover's drift-sensing wobble cannot reach"),
        ("excitation_max_mps: 0.03", "control.excitation_max_mps 0.03: a hover's drift-sensing wobble of at most"),
        ("rate_hz: 80.0", "control.rate_hz 80: at this rate"),
    ):
        profile = tmp_path / "p.yaml"
        profile.write_text(f"control:\n  {setting}\n", encoding="utf-8")
        capfd.readouterr()
        assert main(["profile", "check", str(profile)]) == 2, setting
        err = capfd.readouterr().err
        assert f"{profile}: {words}" in err, err
        assert "Traceback" not in err and "hint:" in err


@pytest.mark.parametrize(("excitation_max_mps", "refused"), [(0.03, True), (0.049, True), (0.05, False), (0.0, False)])
def test_that_a_most_short_of_the_edge_is_refused_naming_it_and_the_smallest_that_works(
    excitation_max_mps: float, refused: bool
) -> None:
    """excitation.py flies such a wobble short (capped, not dropped): at a hover it costs tracking, says nothing."""
    profile = at_hz(1.0, excitation_max_mps=excitation_max_mps)
    flown_mps = float(excitation_amplitude_mps(hover(), profile).max())
    assert flown_mps == pytest.approx(excitation_max_mps)  # flown as asked, to the edge or short of it
    problem = excitation_problem(profile)
    assert (problem is not None) is refused
    if problem is None:
        return
    assert flown_mps < HALF_CELL_MPS
    assert problem.key == "control.excitation_max_mps"
    assert problem.why.startswith(f"control.excitation_max_mps {excitation_max_mps:g}: ")
    assert f"at least {HALF_CELL_MPS:g} m/s" in problem.why and "control.excitation_max_mps: 0" in problem.why
    with pytest.raises(ProfileError, match=r"p\.yaml: control\.excitation_max_mps"):
        check_excitation(profile, "p.yaml")


def test_that_a_rate_whose_fades_drop_the_wobble_is_refused_naming_the_rate_and_the_rates_that_work() -> None:
    """The wobble at 1 Hz fits at the default rate; at 80 Hz its fades' jerk does not: the rate is to blame."""
    problem = excitation_problem(at_hz(1.0, rate_hz=80.0))
    assert problem is not None and problem.key == "control.rate_hz"
    assert problem.why.startswith("control.rate_hz 80: ") and "limits.max_jerk_mps3 4" in problem.why
    assert "control.excitation_max_mps: 0" in problem.why
    low_hz, high_hz = (
        float(part) for part in problem.why.split("control.rate_hz between ")[1].split(" Hz")[0].split(" and ")
    )
    assert (low_hz, high_hz) == working_rates_hz(Profile().limits, at_hz(1.0, rate_hz=80.0).control)
    assert low_hz < 20.0 < high_hz < 80.0
    with pytest.raises(ProfileError, match=r"p\.yaml: control\.rate_hz 80"):
        check_excitation(at_hz(1.0, rate_hz=80.0), "p.yaml")
    # each end of the rates offered flies a hover's wobble to the edge; just past either end it is dropped
    for rate_hz, flown in ((low_hz, True), (high_hz, True), (low_hz - 1, False), (high_hz + 1, False)):
        amplitude = excitation_amplitude_mps(hover(dt_s=1.0 / rate_hz), at_hz(1.0, rate_hz=rate_hz)).max()
        assert bool(amplitude >= HALF_CELL_MPS) is flown, rate_hz


def test_that_a_frequency_no_rate_saves_still_names_the_frequency() -> None:
    problem = excitation_problem(at_hz(2.0, rate_hz=80.0))
    assert problem is not None and problem.key == "control.excitation_hz"


def test_that_a_rate_set_from_the_environment_is_named_by_its_variable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    profile = tmp_path / "p.yaml"
    profile.write_text("name: p\n", encoding="utf-8")
    monkeypatch.setenv("HANDPILOT_CONTROL__RATE_HZ", "80")
    capfd.readouterr()
    assert main(["profile", "check", str(profile)]) == 2
    err = capfd.readouterr().err
    assert "HANDPILOT_CONTROL__RATE_HZ" in err and "control.rate_hz 80: at this rate" in err, err
    assert f"{profile}: control.rate_hz" not in err
