"""`handpilot plan` and `handpilot fly` writing where they cannot: exit 2 naming the path, never an internal error."""

from __future__ import annotations

import itertools
import json
import re
from pathlib import Path
from typing import Any

import pytest
from planning_paths import shape

from controller.cli import main
from controller.planning.planner import make_plan, verify_plan
from controller.planning.volume import PlanRefused
from controller.profile import Profile
from controller.trajectory.io import save_trajectory


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert "internal error" not in err and "Traceback" not in err
    return err


def _circle_planned(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A circle's trajectory (traj.json) and its plan (plan.json) in ``tmp_path``, made by the CLI; its output read."""
    save_trajectory(tmp_path / "traj.json", shape("circle"))
    assert main(["plan", str(tmp_path / "traj.json"), "--out", str(tmp_path / "plan.json")]) == 0
    capsys.readouterr()


def test_that_plan_and_fly_refuse_outputs_they_cannot_write(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    save_trajectory(tmp_path / "traj.json", shape("circle"))
    blocker = tmp_path / "a-file"
    blocker.write_text("", encoding="utf-8")
    assert main(["plan", str(tmp_path / "traj.json"), "--out", str(blocker / "plan.json")]) == 2
    assert f"cannot write {blocker / 'plan.json'}" in _error(capsys)
    assert main(["plan", str(tmp_path / "traj.json"), "--out", str(tmp_path)]) == 2
    assert "it is a folder, not a file" in _error(capsys)
    assert main(["plan", str(tmp_path / "traj.json"), "--out", str(tmp_path / "plan.json")]) == 0
    for option in ("--plot", "--error-plot"):
        assert main(["fly", str(tmp_path / "plan.json"), option, str(blocker / "fly.png")]) == 2
        assert f"cannot write {blocker / 'fly.png'}" in _error(capsys)


def test_that_fly_names_a_backend_nobody_owns_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _circle_planned(tmp_path, capsys)
    assert main(["fly", str(tmp_path / "plan.json"), "--backend", "drone"]) == 2
    err = _error(capsys)
    assert err.count("handpilot fly") == 1 and "sim" in err and "tello" in err


def test_that_a_cut_or_incomplete_plan_or_trajectory_says_how_to_make_a_good_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _circle_planned(tmp_path, capsys)
    for name, command, how in (("traj.json", "plan", "handpilot trajectory"), ("plan.json", "fly", "handpilot plan")):
        text = (tmp_path / name).read_text(encoding="utf-8")
        cut = tmp_path / f"cut-{name}"
        cut.write_text(text[: len(text) // 2], encoding="utf-8")
        extra = ["--out", str(tmp_path / "p2.json")] if command == "plan" else []
        assert main([command, str(cut), *extra]) == 2
        err = _error(capsys)
        assert "not a readable JSON" in err and f"hint: make one with `{how}" in err
        incomplete = tmp_path / f"no-t-{name}"
        data = json.loads(text)
        del data["t_s"]
        incomplete.write_text(json.dumps(data), encoding="utf-8")
        assert main([command, str(incomplete), *extra]) == 2
        err = _error(capsys)
        assert "no 't_s' key" in err and f"hint: make one with `{how}" in err


def test_that_a_recording_or_flight_log_given_as_a_trajectory_or_plan_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """JSON-lines files are no JSON document: the error says what the file is, not "Extra data: line 2"."""
    recording = tmp_path / "rec.jsonl"
    truth = str(tmp_path / "t.csv")
    assert main(["synth", "--shape", "line", "--duration-s", "1", "--out", str(recording), "--truth", truth]) == 0
    log = tmp_path / "flight.jsonl"
    log.write_text('{"t_s": 0.0, "state": "idle"}\n{"t_s": 0.05, "state": "idle"}\n', encoding="utf-8")
    for command, extra, how in (
        ("plan", ["--out", str(tmp_path / "p.json")], "handpilot trajectory"),
        ("fly", ["--backend", "sim", "--no-report"], "handpilot plan"),
    ):
        capsys.readouterr()
        assert main([command, str(recording), *extra]) == 2
        err = _error(capsys)
        assert "it is a handpilot-recording file" in err and "Extra data" not in err, err
        assert f"hint: make one with `{how}" in err
        assert main([command, str(log), *extra]) == 2
        err = _error(capsys)
        assert "it is a flight log (read it with `handpilot report`)" in err and "Extra data" not in err, err
    assert not (tmp_path / "p.json").exists()


def test_that_plan_and_trajectory_files_of_another_version_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _circle_planned(tmp_path, capsys)
    for name, command in (("traj.json", "plan"), ("plan.json", "fly")):
        data = json.loads((tmp_path / name).read_text(encoding="utf-8"))
        data["version"] = 99
        future = tmp_path / f"v99-{name}"
        future.write_text(json.dumps(data), encoding="utf-8")
        extra = ["--out", str(tmp_path / "p2.json")] if command == "plan" else []
        assert main([command, str(future), *extra]) == 2
        assert "version 99; this handpilot reads version 1" in _error(capsys)


def test_that_plan_never_writes_over_its_trajectory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    save_trajectory(tmp_path / "traj.json", shape("circle"))
    before = (tmp_path / "traj.json").read_bytes()
    assert main(["plan", str(tmp_path / "traj.json"), "--out", str(tmp_path / "traj.json")]) == 2
    assert "is the trajectory being read" in _error(capsys)
    assert (tmp_path / "traj.json").read_bytes() == before


def test_that_a_plan_longer_than_the_flight_time_is_refused_before_it_flies(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """From the ground nothing else checks it: the flight-time guard would land the drone halfway through."""
    _circle_planned(tmp_path, capsys)
    short = tmp_path / "short.yaml"
    short.write_text("safety:\n  max_flight_time_s: 2.0\n")
    for argv in (
        ["plan", str(tmp_path / "traj.json"), "--out", str(tmp_path / "p2.json")],
        ["fly", str(tmp_path / "plan.json")],
    ):
        assert main([*argv, "--profile", str(short)]) == 2
        err = _error(capsys)
        assert "longer than safety.max_flight_time_s 2 s: the flight-time guard would land it halfway" in err, err
        assert "raise safety.max_flight_time_s" in err


def _fly_edited(tmp_path: Path, capsys: pytest.CaptureFixture[str], key: str, edit: str) -> tuple[str, dict[str, Any]]:
    """``handpilot fly --json`` of the circle's plan with ``key`` edited by hand (``edit``: "still" sets every
    sample to 0, "twice" doubles it): its standard error and its JSON object."""
    _circle_planned(tmp_path, capsys)
    data = json.loads((tmp_path / "plan.json").read_text(encoding="utf-8"))
    data[key] = [[(0.0 if edit == "still" else 2.0 * v) for v in row] for row in data[key]]
    (tmp_path / "edited.json").write_text(json.dumps(data), encoding="utf-8")
    code = main(["fly", str(tmp_path / "edited.json"), "--backend", "sim", "--no-report", "--json"])
    captured = capsys.readouterr()
    assert "internal error" not in captured.err and "Traceback" not in captured.err
    figures = json.loads(captured.out)
    assert code == 2 == figures["exit_code"] and figures["ticks"] == 0 and figures["took_off"] is False, figures
    assert figures["exit_reason"] == "error" and figures["error"].splitlines()[0] in captured.err
    return captured.err, figures


@pytest.mark.parametrize("edit", ["still", "twice"])
def test_that_a_plan_whose_velocities_disagree_with_its_positions_is_refused_before_takeoff(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: str
) -> None:
    """Flown, the tracker fed the velocities forward and the positions back: the drone drifted 0.74 m before the
    following guard landed it (exit 3). Now nothing flies; the first sample that disagrees is named, by how much."""
    err, _ = _fly_edited(tmp_path, capsys, "velocity_mps", edit)
    assert "the plan's velocity_mps disagrees with its positions between samples" in err, err
    first = re.search(r"between samples (\d+) and (\d+) \(t ([\d.]+) s\) on (\w+): the positions move at ([-\d.]+) m/s,"
                      r" velocity_mps says ([-\d.]+) \(the two samples' mean\), off by ([\d.]+) m/s, over the tolerance"
                      r" ([\d.]+) m/s", err)  # fmt: skip
    assert first is not None, err
    k, moves_mps, says_mps, off_mps, tolerance_mps = (
        int(first[1]), float(first[5]), float(first[6]), float(first[7]), float(first[8])
    )  # fmt: skip
    plan = json.loads((tmp_path / "plan.json").read_text(encoding="utf-8"))
    axis = ("right", "forward", "up").index(first[4])
    rate = [(b[axis] - a[axis]) / plan["dt_s"] for a, b in itertools.pairwise(plan["position_m"])]
    assert all(abs(r) <= tolerance_mps for r in rate[:k]) and abs(rate[k]) > tolerance_mps  # the first named
    assert moves_mps == pytest.approx(rate[k], abs=1e-3) and off_mps > tolerance_mps
    assert says_mps == (0.0 if edit == "still" else pytest.approx(2.0 * rate[k], abs=0.01))
    assert "hint: velocity_mps must be the positions' rate of change" in err


def test_that_a_plan_whose_accelerations_disagree_with_its_velocities_is_refused_before_takeoff(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err, figures = _fly_edited(tmp_path, capsys, "acceleration_mps2", "still")
    assert "the plan's acceleration_mps2 disagrees with its velocities between samples" in err, err
    assert "m/s^2, over the tolerance" in figures["error"]
    assert "hint: acceleration_mps2 must be the velocities' rate of change" in figures["error"]


def test_that_a_plan_made_with_a_higher_jerk_limit_is_refused_with_the_jerk_limit_its_tolerance_came_from() -> None:
    """The tolerance comes from the flying profile's jerk limit, not the plan's: such a plan was refused as
    disagreeing with its positions, the hint pointing only at re-planning. Now it names the jerk limit used."""
    profile = Profile()
    jerky = profile.model_copy(
        update={"limits": profile.limits.model_copy(update={"max_jerk_mps3": (40.0, 40.0, 30.0)})}
    )
    plan = make_plan(shape("line"), jerky)
    verify_plan(plan, jerky)  # flown with the profile it was made with: it agrees
    with pytest.raises(PlanRefused, match="disagrees with its") as refused:
        verify_plan(plan, profile)
    assert "the flying profile's limits.max_jerk_mps3 [4.0, 4.0, 3.0] m/s^3" in str(refused.value.hint)
