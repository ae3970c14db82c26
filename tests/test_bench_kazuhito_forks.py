"""The fork bench reads OWNER__REPO.csv rows through a label mapping and scores them as classify reads them."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "tools" / "bench"
if str(BENCH) not in sys.path:
    sys.path.insert(0, str(BENCH))

import kazuhito_forks  # noqa: E402  (tools/bench/kazuhito_forks.py, beside goals.py)
from gestures import kazuhito_points  # noqa: E402  (tools/bench/gestures.py)

from controller.gestures.poses import DEFAULT_RECOGNIZER  # noqa: E402
from controller.gestures.synthetic_views import sample_views  # noqa: E402
from controller.messages import FloatArray, HandObservation, frozen_array  # noqa: E402

MAPPING = """forks:
  someone/their-gestures:
    labels: [Open, Wave, Fist]
    poses: {Open: open_palm, Fist: fist}
"""


def _read_as(points: FloatArray) -> str:
    hand = HandObservation("", 1.0, frozen_array(np.column_stack((points, np.zeros(21)))))
    return DEFAULT_RECOGNIZER.classify(hand, 1, 1).pose.value


def _keypoint_row(class_id: int, points_px: FloatArray) -> str:
    """A keypoint.csv row as the Kazuhito00 app writes it: mirrored, relative to the wrist, scaled to 1."""
    relative = points_px - points_px[0]
    relative[:, 0] = -relative[:, 0]
    relative = relative / np.abs(relative).max()
    return ",".join([str(class_id), *(f"{v:.6f}" for v in relative.ravel())])


def _hand_read_as(pose: str) -> FloatArray:
    """The first synthetic hand the recogniser reads as ``pose`` (written and read back as a keypoint row)."""
    for points in sample_views(400, seed=3)[1]:
        row = np.array([float(v) for v in _keypoint_row(0, points).split(",")])
        if _read_as(kazuhito_points(row)) == pose:
            return points
    raise AssertionError(f"no synthetic hand read as {pose}")


def _write(tmp_path: Path, rows: list[str], mapping: str = MAPPING, name: str = "someone__their-gestures") -> Path:
    folder = tmp_path / "forks"
    folder.mkdir(exist_ok=True)
    (folder / f"{name}.csv").write_text("\n".join(rows) + "\n")
    (tmp_path / "mapping.yaml").write_text(mapping)
    return folder


def test_that_rows_are_scored_by_their_label_name_and_unmapped_labels_are_skipped(tmp_path: Path) -> None:
    palm, fist = _hand_read_as("open_palm"), _hand_read_as("fist")
    rows = [_keypoint_row(0, palm), _keypoint_row(2, palm), _keypoint_row(1, fist), _keypoint_row(2, fist)]
    folder = _write(tmp_path, rows)
    mapping = kazuhito_forks.load_mapping(tmp_path / "mapping.yaml")
    readings = kazuhito_forks.read_folder(folder, mapping, DEFAULT_RECOGNIZER)
    assert [(r.line, r.truth, r.predicted) for r in readings] == [
        (1, "open_palm", "open_palm"),
        (2, "fist", "open_palm"),  # a palm labelled Fist is a miss
        (4, "fist", "fist"),
    ]  # line 3 (Wave) maps to no pose
    result = kazuhito_forks.score(readings)
    assert result.accuracy == pytest.approx(2 / 3)
    assert result.recall_of("fist") == 0.5


def test_that_the_goals_judge_every_fork(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    palm, fist = _hand_read_as("open_palm"), _hand_read_as("fist")
    folder = _write(tmp_path, [_keypoint_row(0, palm), _keypoint_row(2, palm), _keypoint_row(2, fist)])
    args = [str(folder), "--mapping", str(tmp_path / "mapping.yaml")]
    assert kazuhito_forks.main(args) == 1  # 2 of 3 right: under both goals
    assert "goal pose_right_someone__their-gestures: 0.6667" in capsys.readouterr().out
    loose = ["--goal", "pose_right_someone__their-gestures=0.6", "--goal", "pose_right_overall=0.6"]
    assert kazuhito_forks.main(args + loose) == 0


def test_that_a_point_label_takes_any_pointing_direction() -> None:
    assert kazuhito_forks.reading_group("point_left", "point") == "point"
    assert kazuhito_forks.reading_group("point_left", "fist") == "point_left"


@pytest.mark.parametrize(
    ("rows", "mapping", "name", "message"),
    [
        (["0,1,2,3"], MAPPING, "someone__their-gestures", "someone__their-gestures.csv:1: 4 fields"),
        ([",".join(["7"] + ["0"] * 42)], MAPPING, "someone__their-gestures", "class id '7' is not one of the 3 labels"),
        ([",".join(["0"] + ["x"] * 42)], MAPPING, "someone__their-gestures", ":1: not a number"),
        ([",".join(["0"] * 43)], MAPPING, "other__fork", "other/fork is not in the mapping file"),
        ([",".join(["0"] * 43)], MAPPING, "nounderscores", "name the file OWNER__REPO.csv"),
        ([",".join(["0"] * 43)], MAPPING.replace("fist}", "punch}"), "someone__their-gestures", "use one of"),
        ([",".join(["0"] * 43)], "forks: []", "someone__their-gestures", "wants a 'forks:' mapping"),
        ([",".join(["nan"] + ["0"] * 42)], MAPPING, "someone__their-gestures", ":1: a value is not finite"),
        ([",".join(["inf"] + ["0"] * 42)], MAPPING, "someone__their-gestures", ":1: a value is not finite"),
        ([",".join(["0"] * 43)], MAPPING.replace("fist}", "[fist]}"), "someone__their-gestures", "use one of"),
    ],
)
def test_that_bad_input_is_named_with_its_fix(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], rows: list[str], mapping: str, name: str, message: str
) -> None:
    folder = _write(tmp_path, rows, mapping, name)
    assert kazuhito_forks.main([str(folder), "--mapping", str(tmp_path / "mapping.yaml")]) == 2
    assert message in capsys.readouterr().err


def test_that_a_binary_mapping_a_missing_folder_and_a_file_to_draw_into_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _write(tmp_path, [",".join(["0"] * 43)])
    mapping = tmp_path / "mapping.yaml"
    assert kazuhito_forks.main([str(tmp_path / "nowhere"), "--mapping", str(mapping)]) == 2
    assert "nowhere: not a folder" in capsys.readouterr().err
    assert kazuhito_forks.main([str(folder), "--mapping", str(mapping), "--draw", str(mapping)]) == 2
    assert "--draw" in capsys.readouterr().err
    mapping.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(128, 256)))
    assert kazuhito_forks.main([str(folder), "--mapping", str(mapping)]) == 2
    assert "PNG image, not text" in capsys.readouterr().err
