"""The classify and gestures subcommands end to end: recordings, data sets, models, real images."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from gesture_hands import HEIGHT_PX, WIDTH_PX, frame, observe
from terminal import run_on_a_terminal

from controller.cli import main
from controller.gestures.dataset import RowWriter, read_rows
from controller.gestures.features import hand_features
from controller.messages import Pose
from controller.perception.camera import CameraModel
from controller.perception.model import bundle_problem, cached_model_path
from controller.perception.recording import RecordingWriter
from controller.shared_data import SHARED_DATA, shared_data_missing

needs_landmarker = pytest.mark.skipif(
    bundle_problem(cached_model_path()) is not None, reason="no hand landmarker bundle (run `handpilot setup`)"
)


def mediapipe_samples() -> Path:
    """The shared MediaPipe sample photos (the test skips, saying where they should be, without them)."""
    images = SHARED_DATA / "images" / "mediapipe-samples"
    missing = shared_data_missing(images)
    if missing:
        pytest.skip(missing)
    return images


def _recording(path: Path) -> Path:
    with RecordingWriter(path, CameraModel.from_fov(WIDTH_PX, HEIGHT_PX, 60.0), source="test") as writer:
        writer.write(frame(observe("open_palm", handedness="Left"), 0.0, 0))
        writer.write(frame(None, 0.033, 1))
        writer.write(frame(observe("index_only", roll_deg=-90.0), 0.066, 2))
    return path


def test_that_classify_prints_one_json_object_per_frame(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    recording = _recording(tmp_path / "hands.jsonl")
    assert main(["classify", str(recording), "--json"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [item["frame"] for item in lines] == [0, 1, 2]
    first = lines[0]["hands"][0]
    assert set(first) == {"center", "handedness", "pose", "confidence", "fingers", "command"}
    assert first["pose"] == "open_palm" and first["command"] == "detect" and first["handedness"] == "Left"
    assert first["fingers"] == {"thumb": True, "index": True, "middle": True, "ring": True, "pinky": True}
    assert all(0.0 <= v <= 1.0 for v in first["center"])
    assert lines[1]["hands"] == []
    assert lines[2]["hands"][0]["pose"] == "point_right" and lines[2]["hands"][0]["command"] == "right"


def test_that_classify_says_a_hand_that_commands_nothing_has_no_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The text output showed "-> -" for a pose the command map leaves out (or none)."""
    recording = tmp_path / "hands.jsonl"
    with RecordingWriter(recording, CameraModel.from_fov(WIDTH_PX, HEIGHT_PX, 60.0), source="test") as writer:
        writer.write(frame(observe("shaka"), 0.0, 0))  # thumb and little finger out: none of our poses
        writer.write(frame(observe("open_palm"), 0.033, 1))
    assert main(["classify", str(recording)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("test #0: Right none ") and lines[0].endswith(" -> no command"), lines
    assert lines[1].startswith("test #1: Right open_palm ") and lines[1].endswith(" -> detect"), lines


def test_that_record_says_one_row_of_one_frame_in_the_singular(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It printed "1 rows of open_palm from 1 frames"."""
    argv = ["gestures", "record", "--label", "open_palm", "--source", str(_recording(tmp_path / "hands.jsonl"))]
    assert main([*argv, "--out", str(tmp_path / "rows.csv"), "--max-rows", "1"]) == 0
    assert "handpilot gestures record: 1 row of open_palm from 1 frame -> " in capsys.readouterr().out


def test_that_a_broken_model_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    recording = _recording(tmp_path / "hands.jsonl")
    (tmp_path / "model.json").write_text('{"format": "handpilot-gesture-mlp", "version": 1}')
    assert main(["classify", str(recording), "--model", str(tmp_path / "model.json")]) == 2
    err = capsys.readouterr().err
    assert "gesture model" in err and "hint:" in err and "Traceback" not in err


def test_that_record_from_a_recording_then_train_then_eval_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    recording = _recording(tmp_path / "hands.jsonl")
    rows = tmp_path / "rows.csv"
    assert main(["gestures", "record", "--label", "open_palm", "--source", str(recording), "--out", str(rows)]) == 0
    assert read_rows(rows).labels == (Pose.OPEN_PALM, Pose.OPEN_PALM)  # two frames have a hand
    assert "2 rows of open_palm from 3 frames" in capsys.readouterr().out
    rng = np.random.default_rng(0)
    with RowWriter(rows) as writer:
        for name, pose in (("fist", Pose.FIST), ("v_sign", Pose.V_SIGN), ("open_palm", Pose.OPEN_PALM)):
            for k in range(12):
                hand = observe(name, roll_deg=rng.uniform(-20, 20))
                writer.write(pose, hand_features(hand, WIDTH_PX, HEIGHT_PX), "Right", name, k)
    model = tmp_path / "model.json"
    assert main(["gestures", "train", str(rows), "--out", str(model), "--hidden", "16"]) == 0
    assert "held-out fifth" in capsys.readouterr().out
    png = tmp_path / "confusion.png"
    assert main(["gestures", "eval", str(rows), "--model", str(model), "--png", str(png)]) == 0
    out = capsys.readouterr().out
    assert "precision" in out and "confusion matrix" in out and png.stat().st_size > 0


def test_that_bad_labels_and_inputs_are_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    recording = _recording(tmp_path / "hands.jsonl")
    assert (
        main(["gestures", "record", "--label", "wave", "--source", str(recording), "--out", str(tmp_path / "r.csv")])
        == 2
    )
    assert "unknown pose label" in capsys.readouterr().err
    assert main(["gestures", "eval", str(tmp_path / "missing.csv")]) == 2
    assert main(["gestures", "train", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "m.json")]) == 2


@needs_landmarker
def test_that_real_thumbs_up_photos_are_thumbs_up(capsys: pytest.CaptureFixture[str]) -> None:
    images = mediapipe_samples()
    assert main(["classify", str(images / "thumbs-up.png"), str(images / "hand_thumb_up.jpg"), "--json"]) == 0
    poses = [json.loads(line)["hands"][0]["pose"] for line in capsys.readouterr().out.splitlines()]
    assert poses == ["thumbs_up", "thumbs_up"]


@needs_landmarker
def test_that_labelled_image_folders_are_scored(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    images = mediapipe_samples()
    labels = tmp_path / "labels.csv"
    labels.write_text("filename,label\nthumbs-up.png,thumbs_up\nhand_victory.jpg,v_sign\n")
    assert main(["gestures", "eval", str(images), "--labels", str(labels), "--png", str(tmp_path / "c.png")]) == 0
    out = capsys.readouterr().out
    assert "2 items" in out and "v_sign -> no_hand" in out  # MediaPipe finds no hand in that close-up


def test_that_folders_named_as_mediapipe_names_its_gestures_are_read_as_our_poses(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Thumb_Up/, Victory/, ... (MediaPipe's gesture recognizer's names) were refused: "unknown pose label"."""
    from controller.gestures.tasks import image_labels

    meant = {"Thumb_Up": "thumbs_up", "Thumb_Down": "thumbs_down", "Victory": "v_sign", "Open_Palm": "open_palm",
             "Closed_Fist": "fist", "Pointing_Up": "point_up", "ILoveYou": "none", "None": "none"}  # fmt: skip
    for name in meant:
        (tmp_path / name).mkdir()
        (tmp_path / name / "a.jpg").write_bytes(b"")  # read only once scored: the labels are what is tested
    assert dict((path.parent.name, label) for path, label in image_labels(tmp_path).items) == meant
    (tmp_path / "Thumbs_Sideways").mkdir()
    (tmp_path / "Thumbs_Sideways" / "b.jpg").write_bytes(b"")
    assert main(["gestures", "eval", str(tmp_path), "--png", str(tmp_path / "c.png")]) == 2
    err = capsys.readouterr().err
    assert "unknown pose label 'Thumbs_Sideways'" in err and "MediaPipe's gesture names: Closed_Fist" in err, err


@needs_landmarker
def test_that_a_csv_of_files_and_labels_and_finger_count_folders_are_scored(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    webcam = SHARED_DATA / "images" / "webcam-fingers"
    missing = shared_data_missing(webcam)
    if missing:
        pytest.skip(missing)
    rows = [line.split(",") for line in (webcam / "labels.csv").read_text().splitlines()[1:]]
    picked = {n: [r[0] for r in rows if r[3].startswith(f"{n}-")][:2] for n in (0, 1, 5)}  # filename,...,class
    photos = tmp_path / "photos"
    for n, names in picked.items():
        for name in names:
            (photos / str(n)).mkdir(parents=True, exist_ok=True)
            (photos / str(n) / name).symlink_to(webcam / name)  # a user's LABEL/*.jpg folder, counts as labels
    pose_of = {0: "fist", 1: "point_up", 5: "open_palm"}
    labels = photos / "labels.csv"
    labels.write_text("file,label\n" + "".join(f"{n}/{name},{pose_of[n]}\n" for n, ns in picked.items() for name in ns))
    assert main(["gestures", "eval", str(labels), "--png", str(tmp_path / "poses.png")]) == 0
    out = capsys.readouterr().out
    assert "6 items" in out and "precision" in out and "confusion matrix" in out
    assert main(["gestures", "eval", str(photos), "--png", str(tmp_path / "counts.png")]) == 0
    out = capsys.readouterr().out
    assert "6 items" in out and "5 fingers" in out and (tmp_path / "counts.png").is_file()
    (photos / "fist").mkdir()
    (photos / "fist" / "a.jpg").symlink_to(webcam / picked[0][0])
    assert main(["gestures", "eval", str(photos), "--png", str(tmp_path / "x.png")]) == 2  # counts and poses mixed
    assert "mix" in capsys.readouterr().err
    labels.write_text("file,label\nnot-there.jpg,fist\n")
    assert main(["gestures", "eval", str(labels), "--png", str(tmp_path / "x.png")]) == 2
    assert "not-there.jpg" in capsys.readouterr().err


def test_that_a_missing_input_is_a_usage_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["classify", str(tmp_path / "nothing.png"), "--json"]) == 2
    err = capsys.readouterr().err
    assert "nothing.png" in err and "Traceback" not in err


@needs_landmarker
def test_that_classify_shows_its_progress_on_a_terminal_while_json_goes_to_a_pipe(tmp_path: Path) -> None:
    images = mediapipe_samples()
    folder = tmp_path / "photos"
    folder.mkdir()
    for name in ("thumbs-up.png", "hand_thumb_up.jpg"):
        (folder / name).symlink_to(images / name)
    done, shown = run_on_a_terminal(["classify", str(folder), "--json"])
    assert done.returncode == 0
    assert [json.loads(line)["frame"] for line in done.stdout.decode().splitlines()] == [0, 1]
    assert f"{folder}: 2/2 (100%)".encode() in shown


def test_that_classify_reads_a_recording_once_with_its_fields_unchanged(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    recording = _recording(tmp_path / "hands.jsonl")
    for flag in ("--augment", "--no-augment"):
        assert main(["classify", str(recording), "--json", flag]) == 0
        first = json.loads(capsys.readouterr().out.splitlines()[0])["hands"][0]
        assert set(first) == {"center", "handedness", "pose", "confidence", "fingers", "command"}  # no stills: no reads


@needs_landmarker
def test_that_classify_reads_a_photo_in_every_view_unless_told_not_to(capsys: pytest.CaptureFixture[str]) -> None:
    images = mediapipe_samples()
    assert main(["classify", str(images / "thumbs-up.png"), "--json"]) == 0
    hand = json.loads(capsys.readouterr().out)["hands"][0]
    assert [r["view"] for r in hand["reads"]] == ["direct", "wide"]
    assert hand["pose"] == "thumbs_up" and all(r["pose"] == "thumbs_up" for r in hand["reads"])
    assert hand["read"] in {"direct", "wide"}
    assert main(["classify", str(images / "thumbs-up.png"), "--json", "--no-augment"]) == 0
    once = json.loads(capsys.readouterr().out)["hands"][0]
    assert "reads" not in once and "read" not in once and once["pose"] == "thumbs_up"


STRETCHED = {  # shared photos whose hand MediaPipe misdraws when the photo is stretched 4/3 upright
    "images/webcam-fingers/1528664299.56_pic00088.jpg": "fist",  # drawn with the index up
    "images/webcam-fingers/1528664299.56_pic00096.jpg": "fist",
    "images/webcam-fingers/55_pic00043.jpg": "point_up",  # drawn as a fist
    "video/raise_fist_thumbsup_1280x720.mp4#64": "thumbs_up",  # the thumb drawn as a pointing index
}


def _stretched_photos(folder: Path) -> None:
    """``STRETCHED``'s photos stretched 4/3 upright, written to ``folder`` as 0.png, 1.png, ... (skips without them)."""
    import cv2

    webcam, video = SHARED_DATA / "images" / "webcam-fingers", SHARED_DATA / "video"
    missing = shared_data_missing(webcam) or shared_data_missing(video)
    if missing:
        pytest.skip(missing)
    for number, (name, _) in enumerate(STRETCHED.items()):
        path, _, frame_index = name.partition("#")
        if frame_index:
            capture = cv2.VideoCapture(str(SHARED_DATA / path))
            for _ in range(int(frame_index) + 1):  # decoded in order, as the robustness bench takes its stills
                ok, image = capture.read()
                assert ok
            capture.release()
        else:
            read = cv2.imread(str(SHARED_DATA / path))
            assert read is not None, path
            image = read
        stretched = cv2.resize(image, (image.shape[1], round(image.shape[0] * 4 / 3)), interpolation=cv2.INTER_LINEAR)
        cv2.imwrite(str(folder / f"{number}.png"), stretched)


@needs_landmarker
def test_that_classify_reads_photos_stretched_upright(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _stretched_photos(tmp_path)
    assert main(["classify", str(tmp_path), "--json"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    read = {Path(line["source"]).name: line["hands"][0]["pose"] for line in lines}
    assert read == {f"{number}.png": pose for number, pose in enumerate(STRETCHED.values())}


@needs_landmarker
def test_that_gestures_eval_scores_photos_as_classify_reads_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _stretched_photos(tmp_path)
    labels = tmp_path / "labels.csv"
    labels.write_text("file,label\n" + "".join(f"{n}.png,{pose}\n" for n, pose in enumerate(STRETCHED.values())))
    png = tmp_path / "confusion.png"
    assert main(["gestures", "eval", str(labels), "--png", str(png)]) == 0
    out = capsys.readouterr().out
    assert f"{len(STRETCHED)} items, accuracy 1.000" in out and "read as classify reads it" in out
    assert main(["gestures", "eval", str(labels), "--png", str(png), "--no-augment"]) == 0
    once = capsys.readouterr().out  # the single read misses what the wide view mends (classify --no-augment's)
    assert "read once" in once and f"{len(STRETCHED)} items, accuracy 1.000" not in once


def test_that_record_from_a_recording_damaged_in_the_middle_appends_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The frames before the damage went into the data set, then the command stopped with exit 2: fixing the
    line and recording again doubled them. The damage is found before any row is written."""
    recording = _recording(tmp_path / "hands.jsonl")
    rows = tmp_path / "rows.csv"
    assert main(["gestures", "record", "--label", "open_palm", "--source", str(recording), "--out", str(rows)]) == 0
    kept = rows.read_bytes()
    lines = recording.read_text(encoding="utf-8").splitlines(keepends=True)
    recording.write_text("".join([*lines[:3], "{oops\n", *lines[3:]]), encoding="utf-8")  # after two frames
    capsys.readouterr()
    assert main(["gestures", "record", "--label", "open_palm", "--source", str(recording), "--out", str(rows)]) == 2
    err = capsys.readouterr().err
    assert "line 4: damaged frame" in err and "Traceback" not in err
    assert rows.read_bytes() == kept


@needs_landmarker
def test_that_record_stopped_by_a_bad_image_says_which_rows_it_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Rows of the images before a corrupt one are appended (each is synced): the error said only what was wrong
    with the image, so recording the folder again once it was fixed put those rows in the data set twice."""
    webcam = SHARED_DATA / "images" / "webcam-fingers"
    missing = shared_data_missing(webcam)
    if missing:
        pytest.skip(missing)
    photos = tmp_path / "photos"
    photos.mkdir()
    (photos / "a.jpg").symlink_to(webcam / "1528664299.56_pic00002.jpg")  # an open palm MediaPipe finds
    (photos / "b.png").write_bytes(np.random.default_rng(0).bytes(2048))
    rows = tmp_path / "rows.csv"
    argv = ["gestures", "record", "--label", "open_palm", "--source", str(photos), "--out", str(rows)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"{photos / 'b.png'}: not a readable image" in err and "Traceback" not in err
    assert f"(1 row of open_palm from the frames before it are in {rows}: record only the rest" in err
    assert len(read_rows(rows)) == 1
