"""Hardware-in-the-loop: the whole daemon flies a scripted recording against the mock Tello and lands.

``handpilot run --backend tello:127.0.0.1:PORT --source replay:REC`` runs in a subprocess (it holds
djitellopy's ports); the mock runs here, so the test reads the path it really flew and compares it
with the plan the daemon logged (``reference_m``), on the one monotonic time line both share.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.messages import FlightPhase
from controller.sim.mock_tello import MockTello

pytestmark = [pytest.mark.hil, pytest.mark.usefixtures("udp_8889_lock")]

RUN_TIMEOUT_S = 90.0


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A scripted synthetic recording: appear, draw a circle, OK, pause, OK, lower the hand."""
    out = tmp_path_factory.mktemp("hil-rec")
    rec, truth = out / "rec.jsonl", out / "truth.csv"
    from controller.cli import main

    assert (
        main(
            ["synth", "--shape", "circle", "--script", "full", "--seed", "1", "--out", str(rec), "--truth", str(truth)]
        )
        == 0
    )
    return rec


def fly_daemon(
    hil_run: Any, recording: Path, mock: MockTello, log_dir: Path, extra: tuple[str, ...] = ()
) -> tuple[int, dict[str, Any], str]:
    host, port = mock.address
    argv = [
        sys.executable, "-m", "controller", "run",
        "--source", f"replay:{recording}",
        "--backend", f"tello:{host}:{port}",
        "--log", str(log_dir), "--json-summary", "--status", "off", "--no-report", *extra,  # none reads the report
    ]  # fmt: skip
    result: tuple[int, dict[str, Any], str] = hil_run(argv, timeout_s=RUN_TIMEOUT_S)
    return result


def flown_vs_plan_m(mock: MockTello, log_dir: Path) -> tuple[float, float, float]:
    """Max and RMS distance between where the mock flew and the plan's reference, and the extent ratio."""
    rows = [json.loads(line) for line in (log_dir / "flight.jsonl").read_text().splitlines() if line.strip()]
    executing = [r for r in rows if r.get("reference_m") is not None]
    assert executing, "the daemon never flew the plan"
    t_s = np.array([r["t_s"] for r in executing])
    reference = np.array([r["reference_m"] for r in executing])
    path = list(mock.path)  # one snapshot: the mock's thread may still append (a second read once came out longer)
    path_t = np.array([s.t_s for s in path]) + mock.clock_offset_s
    path_p = np.array([s.position_m for s in path])
    flown = np.column_stack([np.interp(t_s, path_t, path_p[:, i]) for i in range(3)])
    error = np.linalg.norm(flown - reference, axis=1)
    extent_ratio = float(np.ptp(flown[:, :2], axis=0).max() / np.ptp(reference[:, :2], axis=0).max())
    return float(error.max()), float(np.sqrt(np.mean(error**2))), extent_ratio


def test_that_the_daemon_flies_the_recording_through_djitellopy_and_lands(
    hil_run: Any, recording: Path, mock_factory: Callable[[str, int], MockTello], tmp_path: Path
) -> None:
    mock = mock_factory("", 1)
    code, summary, stderr = fly_daemon(hil_run, recording, mock, tmp_path)
    assert code == 0, stderr[-3000:]
    assert summary["landed"] is True and summary["exit_reason"] == "flight complete"
    assert summary["landed_by"] == "command"
    assert "executing" in summary["states_visited"]
    report = mock.summary()
    assert mock.phase is FlightPhase.LANDED
    assert report["takeoffs"] == 1 and report["landings"] == 1 and report["auto_landings"] == 0
    assert report["max_flying_silence_s"] < 1.0  # an rc every tick while flying
    max_m, rms_m, extent_ratio = flown_vs_plan_m(mock, tmp_path)
    assert max_m < 0.15 and rms_m < 0.08, (max_m, rms_m)
    assert 0.8 < extent_ratio < 1.2


def test_that_the_daemon_flies_through_refusals_duplicates_late_replies_and_garbage_and_lands(
    hil_run: Any, recording: Path, mock_factory: Callable[[str, int], MockTello], tmp_path: Path
) -> None:
    # Seed 8 of this SPEC (the dice are seeded per kind): 'command' gets through, the first takeoff and the
    # first land are refused, the first replies all come twice and 300 ms late, one garbage state packet.
    mock = mock_factory("drop=0.1,duplicate=0.3,delay-ms=300,error-rate=0.3,garbage=1", 8)
    code, summary, stderr = fly_daemon(hil_run, recording, mock, tmp_path)
    assert code == 0, stderr[-3000:]
    assert summary["landed"] is True and summary["exit_reason"] == "flight complete"
    report = mock.summary()
    injected = report["faults_injected"]
    assert injected.get("error", 0) >= 2 and injected.get("duplicate", 0) >= 2 and injected.get("garbage") == 1
    assert report["takeoffs"] == 1 and report["auto_landings"] == 0
    assert mock.phase is FlightPhase.LANDED
    assert report["max_flying_silence_s"] < 1.0  # rc kept flowing: never left flying without commands


def test_that_a_busy_wifi_link_late_and_bunched_both_ways_does_not_read_as_a_drone_not_following(
    hil_run: Any, recording: Path, mock_factory: Callable[[str, int], MockTello], tmp_path: Path
) -> None:
    # Each rc and state packet up to 400 ms late, in order (bunched behind a late one): the guard used to
    # land this flight ("up velocity 0.20 m/s reported, -0.06 m/s expected ... it opposes them") and the
    # wrong-sign window read the link's delay as a reversed axis.
    mock = mock_factory("jitter-ms=400", 1)
    code, summary, stderr = fly_daemon(hil_run, recording, mock, tmp_path)
    assert code == 0 and summary["exit_reason"] == "flight complete", (summary.get("failsafe_reason"), stderr[-2000:])
    report = mock.summary()
    assert report["faults_injected"]["late_up"] > 100 and report["faults_injected"]["late_down"] > 100
    assert report["takeoffs"] == 1 and report["landings"] == 1 and report["auto_landings"] == 0
    assert mock.phase is FlightPhase.LANDED


def test_that_fly_flies_a_saved_plan_on_the_mock_tello_with_every_guard_and_lands(
    hil_run: Any, mock_factory: Callable[[str, int], MockTello], tmp_path: Path
) -> None:
    """``handpilot fly PLAN --backend tello:HOST:PORT``: the same loop as ``run``, on the real clock over djitellopy."""
    from controller.messages import Trajectory, frozen_array
    from controller.planning.plan_io import save_plan
    from controller.planning.planner import make_plan
    from controller.profile import Profile
    from controller.sim.synthetic_hand import shape_path

    t_s, path_m = shape_path("figure8", duration_s=6.0, rate_hz=30.0)
    plan = tmp_path / "plan.json"
    save_plan(plan, make_plan(Trajectory(frozen_array(t_s), frozen_array(path_m)), Profile()))
    mock = mock_factory("", 1)
    host, port = mock.address
    argv = [sys.executable, "-m", "controller", "fly", str(plan), "--backend", f"tello:{host}:{port}", "--json",
            "--log", str(tmp_path / "log")]  # fmt: skip
    code, summary, stderr = hil_run(argv, timeout_s=RUN_TIMEOUT_S)
    assert code == 0, stderr[-3000:]
    assert summary["landed"] is True and summary["exit_reason"] == "flight complete"
    assert summary["tracking_rmse_m"] is None  # a real drone cannot say where it truly is ...
    assert 0.0 < summary["estimate_tracking_rmse_m"] < 0.05  # ... the estimate can
    report = mock.summary()
    assert report["takeoffs"] == 1 and report["landings"] == 1 and report["auto_landings"] == 0
    assert mock.phase is FlightPhase.LANDED
    max_m, rms_m, _ = flown_vs_plan_m(mock, tmp_path / "log")
    assert max_m < 0.15 and rms_m < 0.08, (max_m, rms_m)


def test_that_a_battery_below_the_takeoff_minimum_ends_run_and_fly_with_exit_1_and_the_reason_before_any_takeoff(
    hil_run: Any, recording: Path, mock_factory: Callable[[str, int], MockTello], tmp_path: Path
) -> None:
    """``battery-pct=8``: the state string's ``bat`` reaches the daemon through djitellopy, which refuses the takeoff."""
    from controller.messages import Trajectory, frozen_array
    from controller.planning.plan_io import save_plan
    from controller.planning.planner import make_plan
    from controller.profile import Profile
    from controller.sim.synthetic_hand import shape_path

    t_s, path_m = shape_path("circle", duration_s=4.0, rate_hz=30.0)
    plan = tmp_path / "plan.json"
    save_plan(plan, make_plan(Trajectory(frozen_array(t_s), frozen_array(path_m)), Profile()))
    why = "battery 8 % is below the takeoff minimum 30 % (safety.battery_takeoff_min_pct): charge it"
    mock = mock_factory("battery-pct=8", 1)
    host, port = mock.address
    code, run, run_stderr = fly_daemon(hil_run, recording, mock, tmp_path / "run")
    fly_argv = [sys.executable, "-m", "controller", "fly", str(plan), "--backend", f"tello:{host}:{port}", "--json",
                "--no-report"]  # fmt: skip
    fly_code, fly, fly_stderr = hil_run(fly_argv, timeout_s=RUN_TIMEOUT_S)
    for exit_code, summary, stderr in ((code, run, run_stderr), (fly_code, fly, fly_stderr)):
        assert exit_code == 1 and summary["exit_code"] == 1, stderr[-3000:]
        assert summary["exit_reason"] == "takeoff refused: battery low"
        assert f"takeoff refused: {why}" in stderr
        assert "executing" not in summary["states_visited"] and "Traceback" not in stderr
    assert mock.summary()["takeoffs"] == 0 and mock.phase is FlightPhase.LANDED


def test_that_a_takeoff_the_tello_refuses_for_its_battery_ends_as_our_own_battery_refusal_with_exit_1(
    hil_run: Any, recording: Path, mock_factory: Callable[[str, int], MockTello], tmp_path: Path
) -> None:
    """``battery-pct=8`` under a profile whose own minimum is lower (6 %): the drone answers ``error`` to takeoff."""
    mock = mock_factory("battery-pct=8", 1)
    host, port = mock.address
    argv = [sys.executable, "-m", "controller", "run", "--source", f"replay:{recording}",
            "--backend", f"tello:{host}:{port}", "--log", str(tmp_path / "run"), "--json-summary",
            "--status", "off", "--no-report"]  # fmt: skip
    env = {"HANDPILOT_SAFETY__BATTERY_LAND_PCT": "5", "HANDPILOT_SAFETY__BATTERY_TAKEOFF_MIN_PCT": "6"}
    code, summary, stderr = hil_run(argv, timeout_s=RUN_TIMEOUT_S, env=env)
    assert code == 1 and summary["exit_code"] == 1, stderr[-3000:]
    assert summary["exit_reason"] == "takeoff refused: battery low" and summary["took_off"] is False
    assert "still on the ground" in summary["failsafe_reason"]
    assert "(never took off, exit 1)" in stderr and "Traceback" not in stderr
    assert mock.summary()["takeoffs"] == 0 and mock.phase is FlightPhase.LANDED


def test_that_a_drone_that_stops_following_is_hovered_and_landed_with_the_reason(
    hil_run: Any, recording: Path, mock_factory: Callable[[str, int], MockTello], tmp_path: Path
) -> None:
    mock = mock_factory("frozen-after-s=17", 1)  # 17 s after 'command': a few seconds into the plan
    code, summary, stderr = fly_daemon(hil_run, recording, mock, tmp_path)
    assert code == 3, stderr[-3000:]
    assert summary["exit_reason"] == "failsafe" and "not following" in summary["failsafe_reason"]
    # The frozen drone's reports are not learnt as a weak drone's: the gain flown stays near the mock's 0.78
    # (when they were, the run ended at 0.59-0.62: docs/hil-faults.md)
    assert summary["identified"]["velocity_gain"] > 0.67, summary["identified"]
    assert summary["landed_by"] == "command" and summary["landed"] is True
    report = mock.summary()
    assert report["faults_injected"] == {"frozen": 1}
    assert report["takeoffs"] == 1 and report["landings"] == 1 and report["auto_landings"] == 0
    rows = [json.loads(line) for line in (tmp_path / "flight.jsonl").read_text().splitlines() if line.strip()]
    levels = [r["safety"]["level"] for r in rows]
    assert "hover" in levels and levels.index("hover") < levels.index("land")  # hover first, then land


def test_that_a_reversed_vgx_is_caught_in_flight_and_the_axis_setting_fixes_it(
    hil_run: Any, recording: Path, mock_factory: Callable[[str, int], MockTello], tmp_path: Path
) -> None:
    # The drone of DJITelloPy #96: forward flight reported as negative vgx.
    mock = mock_factory("reversed-vgx=1", 1)
    code, summary, stderr = fly_daemon(hil_run, recording, mock, tmp_path / "default")
    assert code == 3, stderr[-3000:]
    assert "velocity_signs" in summary["failsafe_reason"] or "not following" in summary["failsafe_reason"], summary
    assert summary["landed_by"] == "command" and mock.summary()["auto_landings"] == 0
    mock.stop()  # its state would still reach 127.0.0.1:8890, and djitellopy tells drones apart by address only
    profile = tmp_path / "reversed.yaml"
    profile.write_text("backend:\n  tello:\n    velocity_signs: [-1, 1, 1]\n")
    mock = mock_factory("reversed-vgx=1", 2)
    code, summary, stderr = fly_daemon(hil_run, recording, mock, tmp_path / "fixed", ("--profile", str(profile)))
    assert code == 0 and summary["exit_reason"] == "flight complete", (summary, stderr[-2000:])
    max_m, rms_m, _ = flown_vs_plan_m(mock, tmp_path / "fixed")
    assert max_m < 0.15 and rms_m < 0.08, (max_m, rms_m)
