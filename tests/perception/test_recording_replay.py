"""Recordings of real hand frames replay exactly; broken files keep what came before the bad line."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from queued_worker import QueuedWorker

from controller.clock import FakeClock
from controller.errors import RecordingError, UsageError
from controller.messages import HandFrame, HandReading
from controller.perception.camera import CameraModel
from controller.perception.feed import HandFeed, retimed
from controller.perception.filter import LandmarkFilter
from controller.perception.landmarker import Landmarker
from controller.perception.open_feed import open_feed
from controller.perception.recording import RecordingWriter, iter_frames, read_header
from controller.perception.replay_feed import ReplayFeed
from controller.perception.sources import VideoFileSource
from controller.profile import Profile
from controller.trajectory.hand_reader import HandReader

SOURCE = "video:open_hand_moving_640x360.mp4"


def assert_same_frames(got: list[HandFrame], want: list[HandFrame]) -> None:
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert (a.t_s, a.frame_index, a.width_px, a.height_px, a.source) == (
            b.t_s,
            b.frame_index,
            b.width_px,
            b.height_px,
            b.source,
        )
        assert len(a.hands) == len(b.hands)
        for ha, hb in zip(a.hands, b.hands, strict=True):
            assert (ha.handedness, ha.score) == (hb.handedness, hb.score)
            assert np.array_equal(ha.image, hb.image)
            assert (ha.world_m is None) == (hb.world_m is None)
            if ha.world_m is not None and hb.world_m is not None:
                assert np.array_equal(ha.world_m, hb.world_m)


@pytest.fixture(scope="module")
def real_frames(shared_data: Path, model_path: Path, profile: Profile) -> list[HandFrame]:
    """40 frames of the moving-hand video through MediaPipe and the filter, plus a frame with no hand."""
    frames = []
    landmark_filter = LandmarkFilter(profile.perception.filter)
    with (
        VideoFileSource(shared_data / "video" / "open_hand_moving_640x360.mp4") as source,
        Landmarker(profile.perception, mode="video") as landmarker,
    ):
        for captured in source:
            if captured.index >= 40:
                break
            frames.append(
                landmark_filter.step(landmarker.detect(captured.image_bgr, captured.t_s, captured.index, SOURCE))
            )
    frames.append(HandFrame(t_s=frames[-1].t_s + 0.04, frame_index=40, width_px=640, height_px=360, source=SOURCE))
    return frames


def _record(frames: list[HandFrame], folder: Path, profile: Profile) -> Path:
    camera = CameraModel.from_profile(profile.camera, 640, 360)
    with RecordingWriter(folder, camera, source=SOURCE, profile=profile.model_dump(mode="json")) as writer:
        for frame in frames:
            writer.write(frame)
    return writer.path


def test_that_a_recording_replays_to_identical_hand_frames(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile
) -> None:
    path = _record(real_frames, tmp_path / "run", profile)
    assert path == tmp_path / "run" / "recording.jsonl"
    header = read_header(tmp_path / "run")
    assert header.camera.width_px == 640 and header.source == SOURCE and header.profile is not None
    assert_same_frames(list(iter_frames(path)), real_frames)


def test_that_a_replay_feed_started_at_the_first_stamp_returns_the_recorded_frames(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile
) -> None:
    path = _record(real_frames, tmp_path, profile)
    feed = ReplayFeed(path, start_s=real_frames[0].t_s, reader=HandReader(profile))
    assert isinstance(feed, HandFeed)
    feed.start()
    got = [feed.latest(frame.t_s) for frame in real_frames]
    assert all(reading is not None for reading in got)
    assert_same_frames([r.frame for r in got if r is not None], real_frames)
    assert feed.finished and feed.error is None
    assert feed.stats()["frames_returned"] == len(real_frames)


def test_that_a_replay_on_a_fake_clock_is_rebased_and_the_same_every_run(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile
) -> None:
    path = _record(real_frames, tmp_path, profile)

    def run() -> list[tuple[float, int]]:
        clock = FakeClock(100.0)
        feed = open_feed(f"replay:{path}", profile, clock, start_s=100.0, reader=HandReader(profile))
        feed.start()
        seen = []
        while not feed.finished:
            reading = feed.latest(clock.now_s())
            if reading is not None:
                seen.append((reading.t_s, reading.frame.frame_index))
            clock.advance(0.05)
        feed.stop()
        return seen

    first = run()
    assert first == run()
    assert first[0] == (100.0, 0)
    duration_s = real_frames[-1].t_s - real_frames[0].t_s
    assert first[-1][1] == 40 and first[-1][0] == pytest.approx(100.0 + duration_s)
    assert all(t_s <= 100.0 + 0.05 * n + 1e-9 for n, (t_s, _) in enumerate(first))


def test_that_nothing_is_returned_before_the_first_frame(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile
) -> None:
    feed = ReplayFeed(_record(real_frames, tmp_path, profile), start_s=10.0, reader=HandReader(profile))
    assert feed.latest(9.99) is None
    assert not feed.finished


def test_that_a_torn_last_line_is_dropped_with_a_warning_and_the_frames_before_kept(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile
) -> None:
    path = _record(real_frames, tmp_path, profile)
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])  # cut in the last frame line
    warnings: list[str] = []
    kept = list(iter_frames(path, warn=warnings.append))
    assert_same_frames(kept, real_frames[:40])
    (warning,) = warnings
    assert "line 42: a torn last line" in warning and "the 40 frames before it are used" in warning
    feed = ReplayFeed(path, start_s=real_frames[0].t_s, reader=HandReader(profile))
    assert feed.error is None and len(feed.frames) == 40


@pytest.mark.parametrize(
    ("keep", "expected"),
    [
        (0, "the file is empty: no header, no frame"),
        (60, "line 1: the header is cut off (the file ends inside it)"),
    ],
    ids=["empty", "header-cut"],
)
def test_that_a_recording_cut_short_before_its_first_frame_says_so(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile, keep: int, expected: str
) -> None:
    """A recording cut off in its header (or never written) is named as that, not as some other kind of file."""
    path = _record(real_frames, tmp_path, profile)
    path.write_text(path.read_text()[:keep])
    with pytest.raises(RecordingError) as caught:
        read_header(path)
    assert str(caught.value).startswith(f"{path}: {expected}"), caught.value
    assert "record it again" in str(caught.value)


def test_that_a_recording_another_run_is_writing_is_refused_and_kept(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile
) -> None:
    """Two runs given one --record, neither with a frame when they started: the second one's writer, opened at its
    first frame, truncated the first's recording and wrote over it."""
    camera = CameraModel.from_profile(profile.camera, 640, 360)
    with RecordingWriter(tmp_path, camera, source=SOURCE) as first:
        with pytest.raises(UsageError, match="is being written by another run right now"):
            RecordingWriter(tmp_path, camera, source=SOURCE)
        for frame in real_frames:
            first.write(frame)
    assert_same_frames(list(iter_frames(first.path)), real_frames)


def test_that_a_recording_given_through_a_pipe_is_named_a_pipe_not_said_to_have_no_header(
    tmp_path: Path, profile: Profile
) -> None:
    """`trajectory <(zcat rec.jsonl.gz)`: the header's read took the pipe's first line, the frames' read then found
    the second and said "line 1: not a handpilot recording (no header)" of a recording."""
    camera = CameraModel.from_profile(profile.camera, 640, 360)
    with RecordingWriter(tmp_path, camera, source=SOURCE) as writer:
        pass
    for read in (read_header, lambda path: list(iter_frames(path))):
        out, into = os.pipe()
        os.write(into, writer.path.read_bytes())
        os.close(into)
        try:
            with pytest.raises(RecordingError, match="a pipe, not a file") as caught:
                read(f"/dev/fd/{out}")
        finally:
            os.close(out)
        assert "save it to a file first" in str(caught.value.hint)


def test_that_another_handpilot_file_given_as_a_recording_is_named(tmp_path: Path) -> None:
    """The steps mixed up (a plan given to `trajectory`): the file is named as what it is."""
    plan = tmp_path / "plan.json"
    plan.write_text('{"format": "handpilot-plan", "version": 1}\n')
    with pytest.raises(RecordingError, match="not a handpilot recording \\(no header\\): it is a handpilot-plan file"):
        read_header(plan)


@pytest.mark.parametrize(
    "damage",
    ["garbage", "nan", "twenty-landmarks", "nul", "one-point", "huge", "score"],
)
def test_that_damage_in_the_middle_is_refused_naming_the_line_everywhere(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile, damage: str
) -> None:
    path = _record(real_frames, tmp_path, profile)
    lines = path.read_text().splitlines(keepends=True)
    with_hand = next(i for i in range(5, len(lines)) if '"image"' in lines[i])
    frame = json.loads(lines[with_hand])
    hand = frame["hands"][0]
    if damage == "garbage":
        lines[with_hand] = "{oops\n"
    elif damage == "nul":
        lines[with_hand] = "\x00" * 40 + "\n"
    else:
        if damage == "nan":
            hand["image"][3][0] = float("nan")
        elif damage == "twenty-landmarks":
            hand["image"] = hand["image"][:20]
        elif damage == "one-point":
            hand["image"] = [[0.5, 0.5, 0.0]] * 21
        elif damage == "huge":
            hand["image"][0][1] = 1e308
        elif damage == "score":
            hand["score"] = 7.0
        lines[with_hand] = json.dumps(frame) + "\n"
    path.write_text("".join(lines))
    with pytest.raises(RecordingError, match=f"line {with_hand + 1}: damaged frame") as caught:
        list(iter_frames(path))
    assert caught.value.line_number == with_hand + 1
    with pytest.raises(RecordingError, match=f"line {with_hand + 1}"):
        ReplayFeed(path, start_s=0.0, reader=HandReader(profile))  # a replay refuses it too, before anything flies


def test_that_frames_out_of_time_order_are_an_error_naming_the_line(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile
) -> None:
    path = _record(real_frames, tmp_path, profile)
    lines = path.read_text().splitlines(keepends=True)
    path.write_text(lines[0] + "".join(reversed(lines[1:])))
    with pytest.raises(RecordingError, match=r"line 3: frame at .* comes after one at .*out of time order"):
        list(iter_frames(path))


def test_that_an_impossible_camera_in_the_header_is_refused(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile
) -> None:
    path = _record(real_frames, tmp_path, profile)
    lines = path.read_text().splitlines(keepends=True)
    header = json.loads(lines[0])
    header["camera"]["fx_px"] = 0
    path.write_text(json.dumps(header) + "\n" + "".join(lines[1:]))
    with pytest.raises(RecordingError, match="line 1: impossible camera"):
        list(iter_frames(path))
    header["camera"].update(fx_px=554.26, distortion=[1e5, 0, 0, 0])  # R2's F4: undistorted, no hand reads
    path.write_text(json.dumps(header) + "\n" + "".join(lines[1:]))
    with pytest.raises(RecordingError, match=r"line 1: impossible camera in header: distortion \[100000.0"):
        list(iter_frames(path))
    header["camera"].update(fx_px=0.9, fy_px=0.9, cx_px=0.5, cy_px=0.5, distortion=[])  # R2's F9: normalised units
    path.write_text(json.dumps(header) + "\n" + "".join(lines[1:]))
    with pytest.raises(RecordingError, match=r"line 1: impossible camera in header: fx_px 0.9 is a 179.\d deg field"):
        list(iter_frames(path))


@pytest.mark.parametrize(("edit", "said"), [("drop", "width missing"), (-640, "width -640"), (0, "width 0")])
def test_that_a_frame_without_a_positive_size_is_refused_naming_its_line(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile, edit: object, said: str
) -> None:
    """A frame line without width/height was read as 0x0 (no pose read, "hold the open palm" blamed the hand), a
    negative one rescaled the camera by it, silently (R2's F7). Now refused, naming the line. Test fails before."""
    path = _record(real_frames, tmp_path, profile)
    lines = path.read_text().splitlines(keepends=True)
    frame = json.loads(lines[2])
    if edit == "drop":
        del frame["width"]
    else:
        frame["width"] = edit
    path.write_text("".join([*lines[:2], json.dumps(frame) + "\n", *lines[3:]]))
    with pytest.raises(RecordingError, match=rf"line 3: damaged frame \({said}: each frame needs its image's width"):
        list(iter_frames(path))


def test_that_frames_after_gives_every_frame_in_a_window(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile
) -> None:
    feed = ReplayFeed(_record(real_frames, tmp_path, profile), start_s=0.0, reader=HandReader(profile))
    window = feed.frames_after(0.1, 0.3)
    assert all(isinstance(f, HandFrame) for f in window)  # what perception made, as a recording holds it
    assert [f.frame_index for f in window] == [i for i, f in enumerate(feed.frames) if 0.1 < f.t_s <= 0.3]
    assert window and feed.frames_after(0.3, 0.3) == []


def test_that_a_replay_opened_without_a_start_is_placed_at_the_loops_first_read(tmp_path: Path) -> None:
    from controller.clock import FakeClock
    from controller.messages import HandFrame
    from controller.perception.camera import CameraModel
    from controller.perception.recording import RecordingWriter

    path = tmp_path / "rec.jsonl"
    with RecordingWriter(path, CameraModel.from_fov(640, 480, 60.0)) as writer:
        for k in range(5):
            writer.write(HandFrame(t_s=100.0 + k / 30, frame_index=k, width_px=640, height_px=480))
    clock = FakeClock(3.0)
    feed = ReplayFeed(path, start_s=None, reader=HandReader(Profile()))
    clock.advance(8.0)  # a slow connect to the drone before the feed starts
    feed.start()
    clock.advance(2.0)  # libraries loading, on a loaded machine, before the loop's first tick
    first = feed.latest(clock.now_s())
    assert first is not None and first.frame.frame_index == 0 and first.t_s == 13.0
    assert [f.frame_index for f in feed.frames_after(13.0, 13.0 + 2.5 / 30)] == [1, 2]


def _blank_recording(path: Path, count: int) -> Path:
    """``count`` frames with no hand, 30 a second, stamped as a machine's monotonic clock would (100 s on)."""
    with RecordingWriter(path, CameraModel.from_fov(640, 480, 60.0)) as writer:
        for k in range(count):
            writer.write(HandFrame(t_s=100.0 + k / 30, frame_index=k, width_px=640, height_px=480))
    return path


def test_that_a_replay_placed_at_the_first_read_stamps_its_frames_on_the_worker_not_the_loop(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first read fixes the offset and stamps only the frame it hands out; every other frame is stamped once,
    on the worker, a slice after each tick, so that no later read copies a frame on the loop."""
    from controller.perception import replay_feed

    count = 300
    feed = ReplayFeed(_blank_recording(tmp_path / "rec.jsonl", count), start_s=None, reader=HandReader(Profile()))
    stamped: list[float] = []

    def counted(reading: HandReading, t_s: float) -> HandReading:
        stamped.append(t_s)
        return retimed(reading, t_s)

    monkeypatch.setattr(replay_feed, "retimed", counted)
    monkeypatch.setattr(replay_feed, "STAMP_SLICE_FRAMES", 120)
    jobs = QueuedWorker()
    feed.start(jobs)
    first = feed.latest(13.0)
    assert first is not None and first.frame.frame_index == 0 and first.t_s == 13.0
    assert stamped == [13.0] and len(jobs.waiting) == 1  # the first read's own frame; the rest is the worker's
    jobs.run_all()  # the tick is over
    assert len(stamped) == 120
    for tick in (1, 2):
        reading = feed.latest(13.0 + tick / 20)
        assert reading is not None and len(jobs.waiting) == 1 and len(stamped) == 120 * tick  # read, not stamped
        jobs.run_all()
    assert len(stamped) == count  # each frame once: the first read's is not stamped again
    assert feed.latest(13.2) is not None and not jobs.waiting  # nothing more to post

    def copied_on_the_loop(reading: HandReading, t_s: float) -> HandReading:
        raise AssertionError("a frame was stamped on the loop after the worker stamped them all")

    monkeypatch.setattr(replay_feed, "retimed", copied_on_the_loop)
    offset_s = 13.0 - 100.0
    for k in range(count):
        reading = feed.latest(100.0 + k / 30 + offset_s)
        assert reading is not None and reading.frame.frame_index == k
    assert [r.t_s for r in feed.frames] == [100.0 + k / 30 + offset_s for k in range(count)]
    assert [f.frame_index for f in feed.frames_after(13.0, 14.0)] == list(range(1, 31))
    assert feed.finished and not jobs.waiting


def test_that_a_replay_hands_out_a_frame_exactly_from_its_stamp_on_the_callers_clock(tmp_path: Path) -> None:
    """A frame is the newest from the instant its stamp (recording time + offset, as rounded) says, never an
    instant early or late: read at its stamp it is handed out, read one float before it the frame before it is."""
    count = 600
    feed = ReplayFeed(_blank_recording(tmp_path / "rec.jsonl", count), start_s=None, reader=HandReader(Profile()))
    feed.start()
    assert feed.latest(73_456.789) is not None  # placed (a real clock's reading, far from the recording's)
    stamps_s = [reading.t_s for reading in feed.frames]
    for k, stamp_s in enumerate(stamps_s):
        at = feed.latest(stamp_s)
        assert at is not None and at.frame.frame_index == k
    feed = ReplayFeed(
        _blank_recording(tmp_path / "again.jsonl", count), start_s=73_456.789, reader=HandReader(Profile())
    )
    for k, stamp_s in enumerate(stamps_s):
        before = feed.latest(math.nextafter(stamp_s, -math.inf))
        assert (before is None) if k == 0 else (before is not None and before.frame.frame_index == k - 1)
        assert [f.frame_index for f in feed.frames_after(math.nextafter(stamp_s, -math.inf), stamp_s)] == [k]


def test_that_a_replay_reads_every_hand_once_with_the_recordings_camera(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile
) -> None:
    from controller.messages import Pose
    from controller.trajectory.handpose import estimate_hand_pose
    from controller.trajectory.palm_shape import OpenHandEstimator

    path = _record(real_frames, tmp_path, profile)
    feed = ReplayFeed(path, start_s=500.0, reader=HandReader(profile))
    camera = read_header(path).camera
    readings = feed.frames
    assert [r.frame.hand is not None for r in readings] == [r.pose is not None for r in readings]
    assert sum(r.palm is not None for r in readings) >= 30
    open_hand = OpenHandEstimator()  # the user's open hand, learned in frame order as the reader does
    for reading in readings:
        hand = reading.frame.hand
        if hand is None or reading.pose is None:
            continue
        open_hand.update(hand, reading.pose.pose is Pose.OPEN_PALM)
        if reading.palm is None:
            continue
        # The palm pose is PnP with the recording's camera, stamped on the caller's clock.
        hand_m = open_hand.object_for(hand)
        want = estimate_hand_pose(hand, camera, reading.t_s, profile.trajectory.hand_size_scale, hand_m)
        palm = reading.palm
        assert want is not None
        assert palm.t_s == pytest.approx(reading.t_s) and reading.t_s >= 500.0
        assert np.allclose(palm.position_m, want.position_m) and not palm.position_m.flags.writeable


def test_that_a_recording_whose_frames_carry_an_old_analysis_replays_read_afresh(
    real_frames: list[HandFrame], tmp_path: Path, profile: Profile
) -> None:
    """Frame lines written with a per-frame ``analysis`` beside the hands replay as the hands alone say."""
    path = _record(real_frames, tmp_path / "new", profile)
    lines = path.read_text().splitlines(keepends=True)
    old = tmp_path / "old.jsonl"
    stale = {"pose": {"pose": "fist", "confidence": 1.0}, "palm": {"position_m": [9.0, 9.0, 9.0]}}
    old.write_text(lines[0] + "".join(json.dumps({**json.loads(line), "analysis": stale}) + "\n" for line in lines[1:]))
    assert_same_frames(list(iter_frames(old)), real_frames)
    fresh = ReplayFeed(path, start_s=0.0, reader=HandReader(profile)).frames
    replayed = ReplayFeed(old, start_s=0.0, reader=HandReader(profile)).frames
    assert [r.pose for r in replayed] == [r.pose for r in fresh]
    assert any(r.pose is not None and r.pose.pose.value != "fist" for r in replayed)
    for a, b in zip(replayed, fresh, strict=True):
        assert (a.palm is None) == (b.palm is None)
        if a.palm is not None and b.palm is not None:
            assert np.array_equal(a.palm.position_m, b.palm.position_m)
    with RecordingWriter(tmp_path / "again", read_header(old).camera) as writer:  # written anew: frames only
        for reading in replayed:
            writer.write(reading.frame)
    assert all("analysis" not in json.loads(line) for line in writer.path.read_text().splitlines()[1:])


def test_that_a_replay_stamped_on_the_worker_joins_the_heap_the_daemon_froze(tmp_path: Path) -> None:
    """The daemon freezes the heap before the first tick, before the worker stamps the frames: once the last slice
    is stamped they are frozen too (out of every later full collection's walk); unfrozen, nothing is frozen."""
    import gc

    feed = ReplayFeed(_blank_recording(tmp_path / "rec.jsonl", 300), start_s=None, reader=HandReader(Profile()))
    jobs = QueuedWorker()
    feed.start(jobs)
    gc.collect()
    gc.freeze()  # as the daemon does before the first tick
    try:
        frozen = gc.get_freeze_count()
        assert feed.latest(13.0) is not None
        jobs.run_all()  # the first slice of 1000: every frame, the last slice
        stamped = feed.frames
        assert stamped[-1].t_s == pytest.approx(100.0 + 299 / 30 - 87.0)
        assert gc.get_freeze_count() >= frozen + len(stamped)  # each stamped reading, at least
        young = {id(item) for item in gc.get_objects()}  # the collector's generations: the frozen are not in them
        assert not any(id(reading) in young or id(reading.frame) in young for reading in stamped)
    finally:
        gc.unfreeze()
    unfrozen = ReplayFeed(_blank_recording(tmp_path / "two.jsonl", 300), start_s=None, reader=HandReader(Profile()))
    unfrozen.start(jobs)
    assert unfrozen.latest(13.0) is not None
    jobs.run_all()
    assert gc.get_freeze_count() == 0  # no daemon froze it: nothing to join (and no one to unfreeze it)
