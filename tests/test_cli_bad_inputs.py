"""Bad input to the commands a new user tries, found by a sweep of every subcommand: each gets exit 2 and a
message naming what is wrong with a hint, never a traceback, an "internal error" or a library's own noise."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from controller.cli import main


def refused(argv: list[str], capfd: pytest.CaptureFixture[str]) -> str:
    """``handpilot ARGV`` exits 2 with a message and a hint; returns standard error (the file descriptor's)."""
    capfd.readouterr()
    assert main(argv) == 2
    err = capfd.readouterr().err
    assert "Traceback" not in err and "internal error" not in err, err
    assert "hint:" in err, err
    return err


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    rec = tmp_path / "rec.jsonl"
    assert (
        main(["synth", "--shape", "line", "--duration-s", "1", "--out", str(rec), "--truth", str(tmp_path / "t.csv")])
        == 0
    )
    return rec


def test_that_report_refuses_a_recording_and_a_binary_file_as_flight_logs(
    tmp_path: Path, recording: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    err = refused(["report", str(recording), "--out", str(tmp_path / "r.html")], capfd)
    assert f"{recording}: a hand recording, not a flight log" in err and "--log folder" in err
    binary = tmp_path / "flight.jsonl"
    binary.write_bytes(bytes(range(256)) * 8)
    assert "not JSON" in refused(["report", str(binary), "--out", str(tmp_path / "r.html")], capfd)
    not_ticks = tmp_path / "ticks.jsonl"
    not_ticks.write_text('{"t_s": 0.0}\n', encoding="utf-8")
    assert "line 1: not a flight log's tick record" in refused(["report", str(not_ticks)], capfd)
    assert not (tmp_path / "r.html").exists()


def test_that_mock_tello_refuses_a_trace_it_cannot_write_before_it_serves(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("keep me\n", encoding="utf-8")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    mock = ["mock-tello", "--duration-s", "30", "--port", str(port), "--video-port", str(port + 1)]
    err = refused([*mock, "--trace", str(blocker / "t.csv")], capfd)
    assert f"cannot write {blocker / 't.csv'}" in err
    assert "listening" not in capfd.readouterr().out and blocker.read_text(encoding="utf-8") == "keep me\n"


def test_that_synth_never_writes_over_a_recording_or_its_truth_without_force(
    tmp_path: Path, recording: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    truth = tmp_path / "t.csv"
    kept = {path: path.read_bytes() for path in (recording, truth)}
    circle = ["synth", "--shape", "circle", "--duration-s", "1"]
    err = refused([*circle, "--out", str(recording), "--truth", str(tmp_path / "new.csv")], capfd)
    assert f"{recording} already holds a recording" in err and "--force" in err
    err = refused([*circle, "--out", str(tmp_path / "new.jsonl"), "--truth", str(truth)], capfd)
    assert f"{truth} already holds data" in err and "--force" in err
    assert {path: path.read_bytes() for path in kept} == kept
    assert not (tmp_path / "new.jsonl").exists() and not (tmp_path / "new.csv").exists()
    assert main([*circle, "--out", str(recording), "--truth", str(truth), "--force"]) == 0
    assert recording.read_bytes() != kept[recording] and truth.read_bytes() != kept[truth]


def test_that_fly_never_logs_over_an_earlier_flight_log(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    from controller.messages import Trajectory, frozen_array
    from controller.planning.plan_io import save_plan
    from controller.planning.planner import make_plan
    from controller.profile import Profile
    from controller.sim.synthetic_hand import shape_path

    t_s, path_m = shape_path("line", duration_s=2.0, rate_hz=30.0)
    plan = tmp_path / "plan.json"
    save_plan(plan, make_plan(Trajectory(frozen_array(t_s), frozen_array(path_m)), Profile()))
    log = tmp_path / "log"
    assert main(["fly", str(plan), "--log", str(log), "--no-report"]) == 0
    earlier = (log / "flight.jsonl").read_bytes()
    err = refused(["fly", str(plan), "--log", str(log), "--no-report"], capfd)
    assert f"{log / 'flight.jsonl'} already holds a flight log" in err
    assert (log / "flight.jsonl").read_bytes() == earlier


def test_that_mock_tello_never_writes_over_an_earlier_trace(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    trace = tmp_path / "trace.csv"
    trace.write_text("t_s,phase,right_m,forward_m,up_m,yaw_deg,battery_pct\n0.0,landed,0,0,0,0,100\n")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    mock = ["mock-tello", "--duration-s", "30", "--port", str(port), "--video-port", str(port + 1)]
    err = refused([*mock, "--trace", str(trace)], capfd)
    assert f"{trace} already holds data" in err
    assert "listening" not in capfd.readouterr().out and trace.read_text().count("\n") == 2


def test_that_profile_check_names_model_files_that_are_not_there(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    profile = tmp_path / "p.yaml"
    profile.write_text(
        f"perception:\n  model_path: {tmp_path / 'nope.task'}\ngestures:\n  model_path: {tmp_path / 'nope.json'}\n",
        encoding="utf-8",
    )
    capfd.readouterr()
    assert main(["profile", "check", str(profile)]) == 2
    err = capfd.readouterr().err
    assert f"{profile}: perception.model_path: {tmp_path / 'nope.task'} not found" in err
    assert f"{profile}: gestures.model_path: gesture model {tmp_path / 'nope.json'}: file not found" in err
    assert "Traceback" not in err


def test_that_a_profile_error_says_where_to_look_and_not_in_the_validator_s_words(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    profile = tmp_path / "p.yaml"
    profile.write_text("flight_volume:\n  right_m: [1.0, -1.0]\n", encoding="utf-8")
    err = refused(["profile", "check", str(profile)], capfd)
    assert f"{profile}: flight_volume: right_m must be (low, high) with low < high" in err
    assert "Value error" not in err and "docs/profile-schema.md" in err


def test_that_setup_refuses_a_wheel_that_is_not_one_as_bad_input(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    wheel = tmp_path / "mediapipe-0.10.21-py3-none-any.whl"
    wheel.write_text("not a wheel\n", encoding="utf-8")
    assert "is not a readable wheel" in refused(["setup", "--wheel", str(wheel)], capfd)


def test_that_plan_fly_and_synth_name_a_folder_given_as_their_file(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "folder"
    folder.mkdir()
    assert f"{folder}: is a folder, not a JSON trajectory" in refused(
        ["plan", str(folder), "--out", str(tmp_path / "p.json")], capfd
    )
    assert f"{folder}: is a folder, not a JSON flight plan" in refused(["fly", str(folder), "--no-report"], capfd)
    synth = ["synth", "--path", str(folder), "--out", str(tmp_path / "s.jsonl"), "--truth", str(tmp_path / "t.csv")]
    assert f"{folder}: is a folder, not a path CSV" in refused(synth, capfd)


def test_that_a_text_file_given_as_a_video_gets_our_message_alone_with_a_hint(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    video = tmp_path / "hand.mp4"
    video.write_text("hello, not a video\n", encoding="utf-8")
    err = refused(["calibrate", str(video), "--board", "9x6", "--square-mm", "25"], capfd)
    assert [line for line in err.splitlines() if line.strip()] == [
        f"handpilot calibrate: error: {video}: cannot be decoded as a video (corrupt, or a codec FFmpeg lacks)",
        "  hint: check that it plays, or convert it: ffmpeg -i IN -c:v libx264 OUT.mp4",
    ]  # before: FFmpeg's "moov atom not found" and OpenCV's warning came first
