"""`handpilot run` and `handpilot demo` given bad sources, models and output folders: exit 2, one clear message."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from command_json import last_json

from controller.cli import main
from controller.flight.daemon import StatusLine


def _recording(tmp_path: Path) -> Path:
    recording = tmp_path / "rec.jsonl"
    assert main(["synth", "--shape", "line", "--out", str(recording), "--truth", str(tmp_path / "t.csv")]) == 0
    return recording


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert "internal error" not in err and "Traceback" not in err
    return err


@pytest.mark.parametrize("option", ["--record", "--log"])
def test_that_run_refuses_an_output_folder_it_cannot_make_before_flying(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str
) -> None:
    recording = _recording(tmp_path)
    blocker = tmp_path / "a-file"
    blocker.write_text("keep me\n", encoding="utf-8")
    capsys.readouterr()
    argv = ["run", "--source", f"replay:{recording}", "--backend", "sim", "--log", str(tmp_path / "log")]
    assert main([*argv, option, str(blocker / "out")]) == 2
    err = _error(capsys)
    assert f"cannot write {blocker / 'out'}" in err and "hint:" in err
    assert blocker.read_text(encoding="utf-8") == "keep me\n"


def test_that_run_refuses_a_missing_or_corrupt_file_source(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = ["--backend", "sim", "--log", str(tmp_path / "log")]
    assert main(["run", "--source", f"video:{tmp_path / 'nope.mp4'}", *log]) == 2
    assert "no such video file" in _error(capsys)
    corrupt = tmp_path / "hand.jpg"
    corrupt.write_bytes(np.random.default_rng(0).bytes(2048))
    assert main(["run", "--source", str(corrupt), *log]) == 2
    assert "not a readable image" in _error(capsys)


def test_that_run_refuses_a_profile_naming_a_missing_landmarker_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import cv2

    image = tmp_path / "hand.png"
    assert cv2.imwrite(str(image), np.zeros((48, 64, 3), np.uint8))
    profile = tmp_path / "profile.yaml"
    profile.write_text(f"perception:\n  model_path: {tmp_path / 'nope.task'}\n", encoding="utf-8")
    argv = ["run", "--source", str(image), "--backend", "sim", "--profile", str(profile)]
    assert main([*argv, "--log", str(tmp_path / "log")]) == 2
    err = _error(capsys)
    assert "nope.task" in err and "not found" in err and "hint:" in err


def test_that_demo_refuses_an_output_folder_that_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "demo-output"
    blocker.write_text("", encoding="utf-8")
    assert main(["demo", "--out", str(blocker)]) == 2
    assert "is a file where a folder is needed" in _error(capsys)


@pytest.mark.parametrize("held", ["recording.jsonl", "flight.jsonl"])
def test_that_a_demo_into_the_folder_another_demo_is_writing_is_refused_and_leaves_its_files_be(
    held: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The demo deleted its folder's recording and flight log before opening them, past the records' lock: two
    ``demo --out D`` at once each deleted the other's live files. Now both are opened under the lock."""
    from controller.flight.demo import DEMO_SOURCE
    from controller.perception.camera import CameraModel
    from controller.perception.recording import RecordingWriter
    from controller.profile import Profile
    from controller.report.flightlog import FlightLogWriter

    out = tmp_path / "demo"
    out.mkdir()
    first = RecordingWriter(out / "recording.jsonl", CameraModel.from_profile(Profile().camera), source=DEMO_SOURCE)
    first_log = FlightLogWriter(out)  # the first demo, its recording written, its flight under way
    first_log.write({"tick": 0})
    (first.close if held == "flight.jsonl" else first_log.close)()  # the one it holds now
    before = {name: (out / name).stat().st_ino for name in ("recording.jsonl", "flight.jsonl")}
    capsys.readouterr()
    assert main(["demo", "--out", str(out)]) == 2
    assert f"{out / held} is being written by another run right now" in _error(capsys)
    assert (out / held).stat().st_ino == before[held]  # not deleted (and made again) under the first demo
    first.close()
    first_log.close()
    assert (out / "flight.jsonl").read_text() == '{"tick":0}\n'  # the first demo's log, whole


@pytest.mark.skipif(not sys.platform.startswith("linux") or Path("/dev/video99").exists(), reason="needs Linux")
def test_that_run_refuses_a_webcam_with_no_device_before_starting(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["run", "--source", "webcam:99", "--backend", "sim", "--log", str(tmp_path / "log")]) == 2
    err = _error(capsys)
    assert "webcam 99 cannot be opened: there is no /dev/video99" in err and "hint:" in err
    assert not (tmp_path / "log").exists()


def test_that_run_never_records_over_an_earlier_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    recording = _recording(tmp_path)
    folder = tmp_path / "rec"
    folder.mkdir()
    earlier = folder / "recording.jsonl"
    earlier.write_bytes(recording.read_bytes())
    capsys.readouterr()
    argv = ["run", "--source", f"replay:{recording}", "--backend", "sim", "--log", str(tmp_path / "log")]
    assert main([*argv, "--record", str(folder)]) == 2
    assert "already holds a recording" in _error(capsys)
    assert earlier.read_bytes() == recording.read_bytes()


def test_that_run_never_logs_over_an_earlier_flight_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    recording = _recording(tmp_path)
    argv = ["run", "--source", f"replay:{recording}", "--backend", "sim", "--log", str(tmp_path / "log"), "--no-report"]
    assert main(argv) == 0
    earlier = (tmp_path / "log" / "flight.jsonl").read_bytes()
    capsys.readouterr()
    assert main(argv) == 2
    assert "already holds a flight log" in _error(capsys)
    assert (tmp_path / "log" / "flight.jsonl").read_bytes() == earlier


@pytest.mark.parametrize("value", ["nan", "-1", "0", "soon"])
def test_that_run_refuses_a_max_duration_that_is_not_a_positive_number(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["run", "--source", f"replay:{_recording(tmp_path)}", "--backend", "sim", "--max-duration-s", value])
    assert exited.value.code == 2
    assert "--max-duration-s" in _error(capsys)


@pytest.mark.parametrize("given", ["--backend", "profile", "environment"])
def test_that_run_names_where_a_bad_backend_uri_came_from_before_opening_the_source(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, given: str
) -> None:
    """A typo in the profile's backend.uri (or its variable) said only "bad backend URI", as a bad --backend does,
    and only once the camera and the model were open: the user could not tell which to fix."""
    profile = tmp_path / "profile.yaml"
    profile.write_text("backend:\n  uri: drone\n" if given == "profile" else "name: mine\n", encoding="utf-8")
    if given == "environment":
        monkeypatch.setenv("HANDPILOT_BACKEND__URI", "drone")
    argv = ["run", "--source", f"video:{tmp_path / 'nope.mp4'}", "--profile", str(profile)]
    assert main([*argv, *(["--backend", "drone"] if given == "--backend" else [])]) == 2
    err = _error(capsys)
    where = {"--backend": "--backend", "profile": f"{profile}: backend.uri",
             "environment": "$HANDPILOT_BACKEND__URI (environment): backend.uri"}[given]  # fmt: skip
    assert f"error: {where}: bad backend URI: no backend owns 'drone'" in err and "no such video file" not in err


def test_that_a_run_given_the_log_another_run_is_writing_is_refused_and_leaves_it_and_its_profile_be(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Two runs given one --log both passed the start's check, neither having written yet, and then wrote one
    file: the first run's log was lost (measured: two runs 0.5 s apart, one 8 s log left, both exit 0)."""
    from controller.report.flightlog import FlightLogWriter

    recording = _recording(tmp_path)
    first_log = FlightLogWriter(tmp_path / "log")  # the first run, started, its loop not yet ticking
    (tmp_path / "log" / "profile.json").write_text("{}\n")  # the first run's profile, kept beside its log
    capsys.readouterr()
    argv = ["run", "--source", f"replay:{recording}", "--backend", "sim", "--no-report", "--log", str(tmp_path / "log")]
    assert main(argv) == 2
    assert f"{tmp_path / 'log' / 'flight.jsonl'} is being written by another run right now" in _error(capsys)
    first_log.write({"tick": 0})
    first_log.close()
    assert (tmp_path / "log" / "flight.jsonl").read_text() == '{"tick":0}\n'
    assert (tmp_path / "log" / "profile.json").read_text() == "{}\n"  # not replaced by the refused run's


def test_that_a_recording_another_run_wrote_after_this_one_started_is_kept_and_the_run_refused_before_it_connects(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The recording was opened at the first frame: one another run wrote and closed since this run's check was
    found only in flight, and the run flew unrecorded. Now it is taken when the run starts, as the log is: exit 2."""
    import controller.flight.run as run_module
    from controller.errors import refuse_to_replace

    recording = _recording(tmp_path)
    record = tmp_path / "rec" / "recording.jsonl"

    def another_run_writes_after_the_check(target: Path, what: str, hint: str) -> None:
        refuse_to_replace(target, what, hint)
        record.parent.mkdir(exist_ok=True)
        record.write_text("another run's recording\n")

    monkeypatch.setattr(run_module, "refuse_to_replace", another_run_writes_after_the_check)
    capsys.readouterr()
    run = ["run", "--source", f"replay:{recording}", "--backend", "sim", "--no-report", "--json-summary"]
    assert main([*run, "--record", str(tmp_path / "rec")]) == 2
    summary = last_json(*capsys.readouterr())
    assert summary["connected"] is False and summary["took_off"] is False, summary
    assert f"{record} already holds data, written since this run started" in summary["error"]
    assert record.read_text() == "another run's recording\n"


def test_that_a_run_given_the_recording_another_run_is_writing_is_refused_before_it_connects(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It was found at the first frame, after connecting: the run flew the whole flight unrecorded (exit 1)."""
    from controller.errors import open_record

    recording = _recording(tmp_path)
    (tmp_path / "rec").mkdir()
    with open_record(tmp_path / "rec" / "recording.jsonl", "its own"):  # the first run, started, no frame yet
        capsys.readouterr()
        run = ["run", "--source", f"replay:{recording}", "--backend", "sim", "--no-report", "--json-summary"]
        assert main([*run, "--record", str(tmp_path / "rec")]) == 2
    summary = last_json(*capsys.readouterr())
    assert summary["connected"] is False and summary["took_off"] is False, summary
    assert f"{tmp_path / 'rec' / 'recording.jsonl'} is being written by another run right now" in summary["error"]
    assert (tmp_path / "rec" / "recording.jsonl").read_text() == ""


def test_that_a_flight_log_or_recording_whose_disk_fills_in_flight_ends_the_record_not_the_flight(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A full disk (measured on a 150 kB tmpfs) ended the loop in the air with an internal error, the drone left to
    the link's close, "NOT confirmed landed". Now the record ends there and the flight lands as it would; exit 1."""
    import errno

    from controller.report.flightlog import FlightLogWriter

    recording = tmp_path / "rec.jsonl"
    argv = ["synth", "--shape", "line", "--script", "full", "--duration-s", "1", "--size-m", "0.2", "--seed", "1"]
    assert main([*argv, "--out", str(recording), "--truth", str(tmp_path / "t.csv")]) == 0
    write = FlightLogWriter.write
    written = [0]

    def fills_up(self: FlightLogWriter, record: dict[str, object]) -> None:
        if self.records_written == 250:  # in the air: flying the plan at 0.8 m then, on this recording
            raise OSError(errno.ENOSPC, "No space left on device")
        write(self, record)
        written[0] = self.records_written

    monkeypatch.setattr(FlightLogWriter, "write", fills_up)
    shown: list[tuple[int, str]] = []  # what the status line said, each with the number of log lines written by then
    show_message = StatusLine.show_message

    def said(self: StatusLine, text: str) -> None:
        shown.append((written[0], text))
        show_message(self, text)

    monkeypatch.setattr(StatusLine, "show_message", said)
    (tmp_path / "full.jsonl").symlink_to("/dev/full")  # every write: ENOSPC
    capsys.readouterr()
    run = ["run", "--source", f"replay:{recording}", "--backend", "sim", "--no-report", "--json-summary"]
    assert main([*run, "--log", str(tmp_path / "log"), "--record", str(tmp_path / "full.jsonl")]) == 1
    out, err = capsys.readouterr()
    summary = last_json(out, err)
    assert summary["landed"] is True and summary["exit_reason"] == "flight complete", summary
    assert "landing" in summary["states_visited"] and "internal error" not in err
    assert f"cannot write {tmp_path / 'log' / 'flight.jsonl'}: No space left on device" in summary["error"]
    assert f"cannot write {tmp_path / 'full.jsonl'}: No space left on device" in summary["error"]
    assert "hint: free some space on that disk, or give a path on another" in summary["error"]
    assert len((tmp_path / "log" / "flight.jsonl").read_text().splitlines()) == 250  # kept up to the full disk
    # Each said on the status line when it stopped, not only in the summary after landing:
    stopped = {lines: text for lines, text in shown if text.startswith("not recorded from here on")}
    assert f"cannot write {tmp_path / 'full.jsonl'}: No space left on device" in stopped[0], shown  # (first frame)
    assert f"cannot write {tmp_path / 'log' / 'flight.jsonl'}: No space left on device" in stopped[250], shown


def test_that_a_recording_is_written_off_the_loop_thread_every_frame_in_order(tmp_path: Path) -> None:
    """--record json-dumped and flushed each frame on the loop's thread (R2's F1: p99 4 ms a frame on /tmp, a stalled
    disk stalled the tick); now every write (the header's too) runs on the off-tick worker, and the recording still
    holds every frame the feed took in, in order. Test fails before: the writes ran on the loop's thread."""
    import threading

    from controller.backends.sim import SimBackend
    from controller.clock import MonotonicClock
    from controller.flight.daemon import run_daemon
    from controller.perception.recording import RecordingWriter, load_recording
    from controller.perception.replay_feed import ReplayFeed
    from controller.profile import load_profile
    from controller.trajectory.hand_reader import HandReader

    source = tmp_path / "rec.jsonl"
    argv = ["synth", "--shape", "line", "--script", "full", "--duration-s", "1", "--size-m", "0.2", "--seed", "1"]
    assert main([*argv, "--out", str(source), "--truth", str(tmp_path / "t.csv")]) == 0
    writers: list[str] = []  # the thread of each write, the header's first
    write, start = RecordingWriter.write, RecordingWriter.__init__

    def written(self: RecordingWriter, *args: object, **kwargs: object) -> None:
        writers.append(threading.current_thread().name)
        start(self, *args, **kwargs)  # type: ignore[arg-type]

    def wrote(self: RecordingWriter, frame: object) -> None:
        writers.append(threading.current_thread().name)
        write(self, frame)  # type: ignore[arg-type]

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(RecordingWriter, "__init__", written)
        patch.setattr(RecordingWriter, "write", wrote)
        profile = load_profile(None)
        clock = MonotonicClock()  # the real clock: the loop hands its leftovers to the off-tick worker
        feed = ReplayFeed(source, start_s=None, reader=HandReader(profile))
        summary = run_daemon(profile, feed, SimBackend(profile.backend.sim, clock), clock, record_path=tmp_path / "out")
    assert summary.exit_reason == "flight complete" and summary.recording is not None, summary
    loop = threading.current_thread().name
    assert writers and loop not in writers, (loop, set(writers))
    _, frames = load_recording(source)
    _, recorded = load_recording(summary.recording)
    assert len(writers) == len(recorded) + 1  # the header, then each frame once
    assert [f.frame_index for f in recorded] == [f.frame_index for f in frames]  # every frame, in order
    for kept, drawn in zip(recorded, frames, strict=True):
        assert [h.image.tolist() for h in kept.hands] == [h.image.tolist() for h in drawn.hands]


def test_that_a_recording_the_stalled_worker_has_not_yet_written_is_reported_lost_not_removed_as_empty(
    tmp_path: Path,
) -> None:
    """The off-tick worker stalled in the recording's header (a disk that stops answering) past the end-of-run drain:
    the timeout was swallowed, the main thread took the recording for one no frame came to, deleted it under the
    worker and listed it as removed, and nothing said frames were lost (review R3, finding 5)."""
    import threading

    from controller.backends.sim import SimBackend
    from controller.clock import MonotonicClock
    from controller.flight import daemon
    from controller.perception.recording import RecordingWriter, recording_file
    from controller.perception.replay_feed import ReplayFeed
    from controller.profile import load_profile
    from controller.trajectory.hand_reader import HandReader

    source = tmp_path / "rec.jsonl"
    argv = ["synth", "--shape", "line", "--script", "full", "--duration-s", "1", "--size-m", "0.2", "--seed", "1"]
    assert main([*argv, "--out", str(source), "--truth", str(tmp_path / "t.csv")]) == 0
    disk_back = threading.Event()
    start = RecordingWriter.__init__

    def stalled(self: RecordingWriter, *args: object, **kwargs: object) -> None:
        disk_back.wait(60.0)  # the header's write does not return until the test is over
        start(self, *args, **kwargs)  # type: ignore[arg-type]

    try:
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(RecordingWriter, "__init__", stalled)
            patch.setattr(daemon, "DRAIN_TIMEOUT_S", 0.5)
            profile = load_profile(None)
            clock = MonotonicClock()  # the real clock: the records are written on the off-tick worker
            feed = ReplayFeed(source, start_s=None, reader=HandReader(profile))
            backend = SimBackend(profile.backend.sim, clock)
            summary = daemon.run_daemon(profile, feed, backend, clock, record_path=tmp_path / "out")
    finally:
        disk_back.set()
    recording = str(recording_file(tmp_path / "out"))
    assert summary.recording is None and recording not in summary.removed, summary
    assert summary.error is not None and "the disk did not answer in 0.5 s" in summary.error, summary.error
    assert recording in summary.error and summary.exit_code == 1, summary


def test_that_a_run_whose_log_took_no_line_does_not_say_it_wrote_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """With --log on /dev/full the run's last line said "wrote .../full.jsonl", of which nothing was written."""
    recording = _recording(tmp_path)
    (tmp_path / "full.jsonl").symlink_to("/dev/full")  # every write: ENOSPC
    capsys.readouterr()
    run = ["run", "--source", f"replay:{recording}", "--backend", "sim", "--no-report"]
    assert main([*run, "--log", str(tmp_path / "full.jsonl")]) == 1
    wrote = _error(capsys).splitlines()[-1]
    assert "handpilot run: " in wrote and "; wrote " in wrote and "full.jsonl" not in wrote, wrote


@pytest.mark.parametrize(("lost_from_s", "flies"), [(7.3, True), (3.0, False)])
def test_that_a_drawing_cut_at_a_gap_is_said_on_the_confirm_line_or_refused_when_a_fragment_is_left(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], lost_from_s: float, flies: bool
) -> None:
    """The hand lost 0.6-0.7 s while drawing cut the path; the longest piece was flown and nothing said so (R2's F6:
    the recorder's notes never reached the plan). Now the cut is in the plan's notes, on the confirm line, and a cut
    that leaves a fragment (62 % of the drawing here) is refused, saying where the hand was lost. Test fails before:
    no line mentioned it, and the fragment flew."""
    import json

    full = tmp_path / "full.jsonl"
    synth = ["synth", "--shape", "circle", "--script", "full", "--out", str(full), "--truth", str(tmp_path / "t.csv")]
    assert main(synth) == 0
    header, *frames = full.read_text().splitlines()
    cut = []
    for line in frames:
        frame = json.loads(line)
        if lost_from_s <= frame["t_s"] < lost_from_s + 0.7:
            frame["hands"] = []
        cut.append(json.dumps(frame))
    gap = tmp_path / "gap.jsonl"
    gap.write_text("\n".join([header, *cut]) + "\n")
    capsys.readouterr()
    run = ["run", "--source", f"replay:{gap}", "--backend", "sim", "--no-report", "--json-summary"]
    assert main([*run, "--log", str(tmp_path / "log")]) == 0
    out, err = capsys.readouterr()
    summary = last_json(out, err)
    assert summary["took_off"] is flies, summary
    if flies:
        plan_line = next(line for line in err.splitlines() if line.startswith("plan: "))
        assert "the hand was lost for 0.8 s at 6.2 s into the drawing" in plan_line, plan_line
        assert "kept the longest piece, 0.00-6.23 s of the drawing's 7.13 s" in plan_line, plan_line
    else:
        assert "path rejected: the hand was lost for 0.8 s at 1.9 s into the drawing" in err, err
        assert "is 62 % of the drawing" in err and "draw it again" in err


def test_that_a_bad_model_for_the_tello_s_camera_is_refused_before_connecting(tmp_path: Path) -> None:
    """check_live_inputs returned for --source tello before the model check, so a missing landmarker model was
    found only after connecting and streamon (R2's M3). Test fails before: nothing raised."""
    from controller.errors import UsageError
    from controller.flight.run import check_live_inputs
    from controller.profile import PerceptionProfile, Profile

    profile = Profile(perception=PerceptionProfile(model_path=str(tmp_path / "nope.task")))
    with pytest.raises(UsageError, match=r"nope\.task"):
        check_live_inputs("tello", profile)


def _header_only(tmp_path: Path) -> Path:
    """A recording whose recorder stopped before its first frame: a source that gives no frame."""
    header_only = tmp_path / "header-only.jsonl"
    header_only.write_text(_recording(tmp_path).read_text().splitlines()[0] + "\n")
    return header_only


def test_that_a_run_that_saw_no_frame_leaves_no_empty_recording_and_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Before, ``--record`` left a 0-byte recording.jsonl (made when the run started, its header written at the first
    frame) that ``trajectory`` and ``report`` then refused; now a recording the run made and wrote nothing to is
    removed, and the run says so (the flight log, which has its ticks, stays)."""

    source = _header_only(tmp_path)
    capsys.readouterr()
    argv = ["run", "--source", f"replay:{source}", "--backend", "sim", "--no-report", "--json-summary"]
    assert main([*argv, "--record", str(tmp_path / "rec"), "--log", str(tmp_path / "log")]) == 0
    captured = capsys.readouterr()
    summary = last_json(captured.out, captured.err)
    record = tmp_path / "rec" / "recording.jsonl"
    assert not record.exists(), "an empty recording was left behind"
    assert summary["recording"] is None and summary["removed"] == [str(record)], summary
    assert summary["flight_log"] == str(tmp_path / "log" / "flight.jsonl"), summary
    assert Path(summary["flight_log"]).stat().st_size > 0  # its ticks: kept
    assert f"removed the empty {record} (nothing came to it)" in captured.err.splitlines()[-1], captured.err


@contextlib.contextmanager
def _tello_ports_held_by_another_client(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """A Tello backend's connect fails at once within the block: another client holds the ports (a lock of the
    test's own, waited for 0.2 s)."""
    from controller import port_lock
    from controller.port_lock import HELD_ENV, tello_ports

    lock = tmp_path / "ports.lock"
    monkeypatch.setattr(port_lock, "lock_path", lambda namespace=None: lock)
    monkeypatch.setattr("controller.backends.tello.TELLO_PORTS_WAIT_S", 0.2)
    monkeypatch.delenv(HELD_ENV, raising=False)
    with tello_ports(0.0, "another Tello client", path=lock):
        yield


def test_that_a_run_that_ends_before_connecting_leaves_neither_an_empty_log_nor_an_empty_recording(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A failed connect (another Tello client holds the ports) left flight.jsonl and recording.jsonl at 0 bytes, the
    profile.json beside the log, and the summary naming that empty log; now the run removes what it made and never
    wrote to, the profile with its log, and names them."""
    source = _recording(tmp_path)
    capsys.readouterr()
    argv = ["run", "--source", f"replay:{source}", "--backend", "tello:127.0.0.1:9", "--no-report", "--json-summary"]
    with _tello_ports_held_by_another_client(tmp_path, monkeypatch):
        assert main([*argv, "--record", str(tmp_path / "rec"), "--log", str(tmp_path / "log")]) == 1
    captured = capsys.readouterr()
    summary = last_json(captured.out, captured.err)
    assert summary["exit_reason"] == "connect failed", summary
    record, log = tmp_path / "rec" / "recording.jsonl", tmp_path / "log" / "flight.jsonl"
    assert not record.exists() and not log.exists(), "an empty record was left behind"
    assert not (tmp_path / "log" / "profile.json").exists(), "the profile of a log that is gone was left behind"
    assert summary["flight_log"] is None and summary["recording"] is None, summary
    assert sorted(summary["removed"]) == sorted([str(record), str(log)]), summary
    assert "wrote nothing" in captured.err.splitlines()[-1] and f"removed the empty {log}" in captured.err


def test_that_an_empty_file_that_was_there_before_the_run_is_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Only what the run itself made is removed: an empty recording.jsonl made beforehand (``touch``) stays."""

    record = tmp_path / "rec" / "recording.jsonl"
    record.parent.mkdir()
    record.touch()
    source = _header_only(tmp_path)
    capsys.readouterr()
    argv = ["run", "--source", f"replay:{source}", "--backend", "sim", "--no-report", "--json-summary"]
    assert main([*argv, "--record", str(tmp_path / "rec"), "--log", str(tmp_path / "log")]) == 0
    summary = last_json(*capsys.readouterr())
    assert record.exists() and summary["removed"] == [], summary


def test_that_a_run_given_no_log_that_ends_before_connecting_leaves_no_empty_log_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without --log a run makes handpilot-logs/<UTC time>/ for itself: a failed connect left it holding an empty
    flight.jsonl and profile.json; now the folder goes with its unwritten log."""
    source = _recording(tmp_path)
    monkeypatch.chdir(tmp_path)
    with _tello_ports_held_by_another_client(tmp_path, monkeypatch):
        assert main(["run", "--source", f"replay:{source}", "--backend", "tello:127.0.0.1:9", "--no-report"]) == 1
    left = list((tmp_path / "handpilot-logs").iterdir()) if (tmp_path / "handpilot-logs").exists() else []
    assert left == [], f"a failed connect left {left}"
