"""The post-flight report and the run picture of a failsafe flight: the failsafe marked where and why."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from controller.backends.sim import SimBackend
from controller.cli import main
from controller.clock import FakeClock
from controller.flight.daemon import EXIT_FAILSAFE, RunSummary, run_daemon
from controller.perception.camera import CameraModel
from controller.perception.replay_feed import ReplayFeed
from controller.profile import REPO_CONFIG_DIR, Profile
from controller.report.flight_events import flight_events, shown_states
from controller.report.flight_picture import draw_flights, traces
from controller.report.flightlog import read_flight_log
from controller.report.run_report import save_run_profile, write_run_report
from controller.sim.interaction import write_interaction
from controller.trajectory.hand_reader import HandReader

BASE = Profile()
# A cell that empties in flight: the battery guard trips while the plan is flown.
DRAINING = BASE.backend.sim.model_copy(update={"battery_pct": 32.0, "battery_drain_pct_per_min": 240.0})
PROFILE = BASE.model_copy(update={"backend": BASE.backend.model_copy(update={"sim": DRAINING})})


@pytest.fixture(scope="module")
def failsafe_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, RunSummary]:
    folder = tmp_path_factory.mktemp("failsafe")
    recording = write_interaction(folder / "rec.jsonl", CameraModel.from_profile(PROFILE.camera), "circle")
    clock = FakeClock()
    feed = ReplayFeed(recording, start_s=clock.now_s(), reader=HandReader(PROFILE))
    log = folder / "log"
    summary = run_daemon(PROFILE, feed, SimBackend(PROFILE.backend.sim, clock), clock, log_dir=log)
    save_run_profile(log / "flight.jsonl", PROFILE)
    return log, summary


def test_that_the_events_of_a_failsafe_flight_are_found_in_order_with_the_reason(
    failsafe_run: tuple[Path, RunSummary],
) -> None:
    log, summary = failsafe_run
    assert summary.exit_code == EXIT_FAILSAFE and "battery" in summary.failsafe_reason
    records = read_flight_log(log)
    events = flight_events(records)
    kinds = [e.kind for e in events]
    assert kinds[:3] == ["takeoff", "plan start", "failsafe"] and kinds[-1] == "landed"
    failsafe = events[2]
    assert failsafe.detail == summary.failsafe_reason
    trip = next(r for r in records if any(t["event"] == "trip" for t in r["transitions"]))
    assert failsafe.t_s == trip["t_s"]
    assert failsafe.position_m is not None and np.allclose(failsafe.position_m, trip["truth_m"])
    assert failsafe.position_m[2] > 0.5  # in the air, where the drone was when it tripped


def test_that_the_report_is_one_offline_file_marking_the_failsafe_where_and_why(
    failsafe_run: tuple[Path, RunSummary], tmp_path: Path
) -> None:
    log, summary = failsafe_run
    report = write_run_report(log, tmp_path / "report.html")
    text = report.read_text()
    assert f"<title>handpilot run: {log / 'flight.jsonl'}</title>" in text  # what made it: a run
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", text)  # opens offline: nothing fetched
    assert "<script" not in text
    assert "FAILSAFE at" in text and summary.failsafe_reason in text
    row = re.search(r'<tr class="failsafe"><td>([\d.]+) s</td><td>failsafe</td><td>([^<]+)</td>', text)
    assert row is not None and float(row.group(2).split(", ")[2]) > 0.5
    assert text.count("<svg") == 3  # three views, the 3-D view, the timelines
    assert "profile.json (the run&#x27;s own)" in text  # drawn in the volume the run flew in
    for legend in ("plan", "flown (estimate)", "flown (simulator truth)", "flight volume"):
        assert legend in text


def test_that_the_run_picture_draws_the_failsafe_and_the_volume(
    failsafe_run: tuple[Path, RunSummary], tmp_path: Path
) -> None:
    log, _ = failsafe_run
    records = read_flight_log(log)
    found = traces(records)
    assert found.truth_m is not None and len(found.plans) == 1
    assert "failsafe" in [e.kind for e in found.events]
    drawn = draw_flights(records, tmp_path / "flight.png", "t", profile=PROFILE)
    assert drawn is not None and drawn.read_bytes().startswith(b"\x89PNG")


def test_that_handpilot_report_writes_the_report_and_refuses_a_folder_without_a_log(
    failsafe_run: tuple[Path, RunSummary], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log, _ = failsafe_run
    out = tmp_path / "r.html"
    assert main(["report", str(log), "--out", str(out)]) == 0
    assert out.exists() and str(out) in capsys.readouterr().out
    assert main(["report", str(tmp_path / "nothing-here")]) == 2
    assert "flight log not found" in capsys.readouterr().err


def test_that_fly_writes_its_report_beside_the_plan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    recording = write_interaction(tmp_path / "rec.jsonl", CameraModel.from_profile(BASE.camera), "circle")
    trajectory, plan = tmp_path / "traj.json", tmp_path / "plan.json"
    assert main(["trajectory", str(recording), "--out", str(trajectory)]) == 0
    assert main(["plan", str(trajectory), "--out", str(plan)]) == 0
    capsys.readouterr()
    assert main(["fly", str(plan), "--json"]) == 0
    score = json.loads(capsys.readouterr().out)
    report = tmp_path / "plan.report.html"
    assert score["report"] == str(report)
    text = report.read_text()
    assert "handpilot fly" in text
    for event in ("takeoff", "plan start", "land", "landed"):  # the whole flight, from the one loop's ticks
        assert f"<td>{event}</td>" in text
    assert f"rms {100 * score['tracking_rmse_m']:.1f} cm" in text  # the score's own figure, truth against plan


def test_that_a_run_that_never_flew_gets_a_report_saying_so(
    failsafe_run: tuple[Path, RunSummary], tmp_path: Path
) -> None:
    log, _ = failsafe_run
    on_the_ground = [r for r in read_flight_log(log) if r["state"] in ("idle", "detecting")][:60]
    (tmp_path / "flight.jsonl").write_text("".join(json.dumps(r) + "\n" for r in on_the_ground))
    text = write_run_report(tmp_path).read_text()
    assert "Nothing flew." in text and "FAILSAFE" not in text
    assert "config/default.yaml (the run saved no profile" in text


def test_that_a_run_without_events_says_so_and_its_summary_reads_as_words(
    failsafe_run: tuple[Path, RunSummary], tmp_path: Path
) -> None:
    """A run that never took off showed an Events table of headers alone, and its summary as Python wrote it
    ('landed True')."""
    log, _ = failsafe_run
    on_the_ground = [r for r in read_flight_log(log) if r["state"] in ("idle", "detecting")][:60]
    (tmp_path / "flight.jsonl").write_text("".join(json.dumps(r) + "\n" for r in on_the_ground))
    text = write_run_report(
        tmp_path, summary={"exit_reason": "source ended", "exit_code": 0, "landed": True}
    ).read_text()
    assert "<th>landed</th><td>yes</td>" in text and "True" not in text
    assert "<p>Nothing to mark: no takeoff, plan, failsafe or landing.</p>" in text
    assert "<th>where (right, forward, up m)</th>" not in text


def test_that_a_real_drones_report_draws_the_estimate_alone(
    failsafe_run: tuple[Path, RunSummary], tmp_path: Path
) -> None:
    log, summary = failsafe_run
    no_truth = [{**r, "truth_m": None} for r in read_flight_log(log)]  # a Tello reports no position
    (tmp_path / "flight.jsonl").write_text("".join(json.dumps(r) + "\n" for r in no_truth))
    text = write_run_report(tmp_path).read_text()
    assert "flown (estimate)" in text and "flown (simulator truth)" not in text
    assert "tracking estimate - plan" in text and "tracking simulator truth" not in text
    assert summary.failsafe_reason in text


def test_that_fly_no_report_writes_none_and_refuses_it_with_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from controller.messages import Trajectory, frozen_array
    from controller.planning.plan_io import save_plan
    from controller.planning.planner import make_plan
    from controller.sim.synthetic_hand import shape_path

    t_s, path_m = shape_path("line", duration_s=2.0, rate_hz=30.0)
    save_plan(tmp_path / "plan.json", make_plan(Trajectory(frozen_array(t_s), frozen_array(path_m)), Profile()))
    capsys.readouterr()
    assert main(["fly", str(tmp_path / "plan.json"), "--json", "--no-report"]) == 0
    assert json.loads(capsys.readouterr().out)["report"] is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]
    with pytest.raises(SystemExit) as refused:
        main(["fly", str(tmp_path / "plan.json"), "--no-report", "--report", str(tmp_path / "r.html")])
    assert refused.value.code == 2 and "not allowed with argument" in capsys.readouterr().err


def test_that_a_log_cut_off_mid_line_is_reported_with_every_whole_tick_and_a_warning_naming_the_line(
    failsafe_run: tuple[Path, RunSummary], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log, _ = failsafe_run
    text = (log / "flight.jsonl").read_text()
    lines = text.splitlines(keepends=True)
    kept = 200
    torn = tmp_path / "flight.jsonl"
    torn.write_text("".join(lines[:kept]) + lines[kept][: len(lines[kept]) // 2])  # killed while writing tick 201
    warnings: list[str] = []
    records = read_flight_log(torn, warn=warnings.append)
    assert records == [json.loads(line) for line in lines[:kept]]
    assert warnings and f"{torn}: line {kept + 1}: a torn last line" in warnings[0]
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "r.html")]) == 0
    err = capsys.readouterr().err
    assert f"{torn}: line {kept + 1}: a torn last line" in err and "warning" in err
    assert (tmp_path / "r.html").read_text().startswith("<!doctype html>")


def test_that_a_damaged_line_inside_the_log_stays_an_error_naming_file_and_line(
    failsafe_run: tuple[Path, RunSummary], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log, _ = failsafe_run
    lines = (log / "flight.jsonl").read_text().splitlines(keepends=True)
    for damage in (lines[40][:30] + "\n", '{"tick": 40}\n'):  # cut, then not a tick record
        damaged = tmp_path / "flight.jsonl"
        damaged.write_text("".join(lines[:40]) + damage + "".join(lines[41:]))
        assert main(["report", str(tmp_path), "--out", str(tmp_path / "r.html")]) == 2
        err = capsys.readouterr().err
        assert f"{damaged}: line 41:" in err and "hint:" in err and "Traceback" not in err
        assert not (tmp_path / "r.html").exists()


def test_that_a_log_that_is_a_device_or_a_pipe_is_refused_before_it_is_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A log that is a link to /dev/full was read line by line without end (24 GB before the OOM killer)."""
    import os

    (tmp_path / "device").mkdir()
    (tmp_path / "device" / "flight.jsonl").symlink_to("/dev/null")  # (one that ends: this test must end without it)
    os.mkfifo(tmp_path / "pipe.jsonl")
    for log in (tmp_path / "device" / "flight.jsonl", tmp_path / "pipe.jsonl"):
        assert main(["report", str(log), "--out", str(tmp_path / "r.html")]) == 2
        err = capsys.readouterr().err
        assert f"{log}: not a flight log: a device, a pipe or a socket, not a file" in err and "hint:" in err, err
        assert not (tmp_path / "r.html").exists()


def test_that_a_log_without_ticks_is_refused_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for content in ("", "\n", '{"tick": 0, "t_s": 0.0, "sta'):  # empty, blank, only a torn line
        log = tmp_path / "flight.jsonl"
        log.write_text(content)
        assert main(["report", str(log), "--out", str(tmp_path / "r.html")]) == 2
        err = capsys.readouterr().err
        assert f"{log}: the flight log has no ticks" in err and "hint:" in err


def test_that_a_takeoff_the_drone_refused_is_reported_as_refused_not_as_a_failsafe(tmp_path: Path) -> None:
    # The drone refuses below 35 % ('error motor stop'), over our own 30 %: the controller trips, lands, and tells.
    sim = BASE.backend.sim.model_copy(update={"battery_pct": 33.0, "takeoff_min_battery_pct": 35.0})
    profile = BASE.model_copy(update={"backend": BASE.backend.model_copy(update={"sim": sim})})
    recording = write_interaction(tmp_path / "rec.jsonl", CameraModel.from_profile(profile.camera), "circle")
    clock = FakeClock()
    feed = ReplayFeed(recording, start_s=clock.now_s(), reader=HandReader(profile))
    log = tmp_path / "log"
    summary = run_daemon(profile, feed, SimBackend(profile.backend.sim, clock), clock, log_dir=log)
    assert summary.exit_reason == "takeoff refused: battery low" and not summary.took_off
    records = read_flight_log(log)
    assert any(t["event"] == "trip" for r in records for t in r["transitions"])  # the log keeps the trip
    kinds = [e.kind for e in flight_events(records)]
    assert "takeoff refused" in kinds and "failsafe" not in kinds
    text = write_run_report(log).read_text()
    assert "FAILSAFE" not in text and "<td>takeoff refused</td>" in text and "never left the ground" in text
    assert "motor stop" in text
    # The state timeline shows it as what it was: no executing or failsafe band, nothing drawn as a flight.
    shown = shown_states(records)
    assert {r["state"] for r in records} >= {"executing", "failsafe"}  # what the state machine went through
    assert "failsafe" not in shown and "executing" not in shown and "takeoff refused" in shown
    assert shown[-1] == records[-1]["state"] == "idle"
    assert "<td>idle → detecting → confirm → takeoff refused</td>" in text
    assert "Nothing flew." in text
    assert draw_flights(records, tmp_path / "refused.png", title="refused") is None


def test_that_peak_speed_is_the_commanded_flight_and_the_drones_own_landing_is_told_apart(
    failsafe_run: tuple[Path, RunSummary], tmp_path: Path
) -> None:
    """The drone's own descent (faster than the up limit in the simulator) is no limit broken in the report."""
    log, _ = failsafe_run
    records = read_flight_log(log)

    def fastest(phase: str) -> float:
        return max(abs(float(r["telemetry"]["velocity_mps"][2])) for r in records
                   if r.get("telemetry") and r["telemetry"]["phase"] == phase)  # fmt: skip

    flying_mps, landing_mps = fastest("flying"), fastest("landing")
    assert landing_mps > PROFILE.limits.max_velocity_mps[2]  # else this test shows nothing
    text = write_run_report(log, tmp_path / "report.html").read_text()
    peak = re.search(r"<th>peak speed</th><td>([^<]+)</td>", text)
    assert peak is not None and f"up {flying_mps:.2f}/" in peak.group(1)
    assert f"up to {landing_mps:.2f} m/s vertical (the drone&#x27;s own" in text


def test_that_the_timelines_legends_cover_no_pane(failsafe_run: tuple[Path, RunSummary]) -> None:
    """A run's last events (land, landed) and its landing are at the right end of every pane: no legend over them."""
    from controller.report.flight_figures import figure_timelines
    from controller.report.run_report import series_of

    log, _ = failsafe_run
    records = read_flight_log(log)
    figure = figure_timelines(series_of(records, PROFILE, flight_events(records)))
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    legends = [(axes, axes.get_legend()) for axes in figure.axes if axes.get_legend() is not None]
    assert len(legends) == 3  # tracking error, speed, battery and height
    panes = [axes.get_window_extent(renderer) for axes in figure.axes]
    covering = [legend for _, legend in legends if any(legend.get_window_extent(renderer).overlaps(p) for p in panes)]
    figure.clf()
    assert not covering


def test_that_a_run_profile_todays_checks_refuse_says_how_to_draw_the_report_anyway(
    failsafe_run: tuple[Path, RunSummary], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An older run's profile.json may fail checks added since (a partial command_map): the log is still good."""
    log, _ = failsafe_run
    old = tmp_path / "old"
    old.mkdir()
    (old / "flight.jsonl").write_text((log / "flight.jsonl").read_text())
    saved = json.loads((log / "profile.json").read_text())
    saved["gestures"]["command_map"] = {"thumbs_up": "up"}
    (old / "profile.json").write_text(json.dumps(saved))
    assert main(["report", str(old)]) == 2
    err = capsys.readouterr().err
    assert f"{old / 'profile.json'}: the run's own profile is refused by this handpilot's checks" in err
    assert "no pose for ['detect'" in err and "handpilot report DIR --profile FILE" in err
    assert main(["report", str(old), "--profile", str(REPO_CONFIG_DIR / "default.yaml")]) == 0
