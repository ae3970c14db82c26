"""Hands that are not the model hand: drawn builds, builds from real world landmarks, and `synth` using them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.errors import UsageError
from controller.hands.hand_body import (
    PARENT,
    body_from_landmarks,
    body_landmarks_m,
    load_hand_file,
    model_body,
    varied_body,
)
from controller.hands.hand_model import OK_SIGN, OPEN_PALM, PALM_CENTRE_INDICES, RELAXED, hand_landmarks_m
from controller.perception.recording import load_recording
from controller.shared_data import SHARED_DATA, shared_data_missing

THUMB_UP_PHOTO = SHARED_DATA / "images" / "mediapipe-samples" / "hand_thumb_up.jpg"
THUMB_UP_MISSING = shared_data_missing(THUMB_UP_PHOTO)


def _bone_lengths(points: np.ndarray) -> np.ndarray:
    return np.array([np.linalg.norm(points[i] - points[p]) for i, p in enumerate(PARENT) if p >= 0])


def test_that_the_model_body_is_the_model_hand() -> None:
    for shape in (OPEN_PALM, OK_SIGN):
        assert np.allclose(body_landmarks_m(model_body(), shape), hand_landmarks_m(shape), atol=1e-12)
    # a bent thumb: the same bone directions, with the open hand's bone lengths
    body, model = body_landmarks_m(model_body(), RELAXED), hand_landmarks_m(RELAXED)
    for i, p in enumerate(PARENT):
        if p >= 0:
            a, b = body[i] - body[p], model[i] - model[p]
            assert a @ b / (np.linalg.norm(a) * np.linalg.norm(b)) > 1.0 - 1e-9
    assert np.allclose(_bone_lengths(body), _bone_lengths(hand_landmarks_m(OPEN_PALM)))


def test_that_varied_bodies_differ_per_seed_by_about_the_asked_spread() -> None:
    model = _bone_lengths(hand_landmarks_m(OPEN_PALM))
    ratios = []
    for seed in range(40):
        body = varied_body(0.15, np.random.default_rng(seed))
        points = body_landmarks_m(body, OPEN_PALM)
        assert np.allclose(points[list(PALM_CENTRE_INDICES)].mean(axis=0), 0.0, atol=1e-12)
        ratios.append(_bone_lengths(points) / model)
    spread = float(np.std(np.log(np.array(ratios))))
    assert 0.08 < spread < 0.25  # 15% asked: a per-finger and a per-phalanx factor, clipped at 2 sigma
    assert not np.allclose(ratios[0], ratios[1])
    same = body_landmarks_m(varied_body(0.15, np.random.default_rng(3)), OPEN_PALM)
    assert np.array_equal(same, body_landmarks_m(varied_body(0.15, np.random.default_rng(3)), OPEN_PALM))


def test_that_a_varied_hand_still_closes_its_ok_ring() -> None:
    for seed in range(20):
        ok = body_landmarks_m(varied_body(0.2, np.random.default_rng(seed)), OK_SIGN)
        assert np.linalg.norm(ok[4] - ok[8]) < 0.02  # thumb tip at the index tip, whatever the lengths


def test_that_a_build_is_recovered_from_the_world_landmarks_of_its_own_hand_in_any_pose_and_side() -> None:
    body = varied_body(0.15, np.random.default_rng(7))
    rotation = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0]
    for handedness in ("Right", "Left"):
        world = body_landmarks_m(body, RELAXED, handedness=handedness) @ rotation.T
        recovered = body_from_landmarks(world, handedness)
        joints = [i for i, p in enumerate(PARENT) if p >= 0 and i not in (1, 5, 9, 13, 17)]
        assert np.allclose(recovered.bone_scale[joints], body.bone_scale[joints], atol=1e-9)
        again = body_landmarks_m(recovered, OPEN_PALM)
        assert np.allclose(_bone_lengths(again), _bone_lengths(body_landmarks_m(body, OPEN_PALM)), atol=1e-9)


def test_that_bad_spreads_and_bad_hand_files_are_refused(tmp_path: Path) -> None:
    for spread in (-0.1, 0.5, float("nan")):
        with pytest.raises(UsageError):
            varied_body(spread, np.random.default_rng(0))
    empty = tmp_path / "none.jsonl"
    empty.write_text(json.dumps({"source": "x", "frame": 0, "hands": []}) + "\n")
    broken = tmp_path / "broken.jsonl"
    broken.write_text("{not json\n")
    for file in (empty, broken, tmp_path / "missing.jsonl"):
        with pytest.raises(UsageError):
            load_hand_file(file)
    with pytest.raises(UsageError):
        body_from_landmarks(np.zeros((21, 3)), "Right")


def test_that_a_hand_file_pretty_printed_or_collected_into_a_list_is_read(tmp_path: Path) -> None:
    """`jq . hand.jsonl` or `python -m json.tool` output was refused: "line 1 is not JSON"."""
    world = body_landmarks_m(varied_body(0.2, np.random.default_rng(5)), RELAXED)
    frame = {"source": "photo.jpg", "frame": 0, "hands": [{"handedness": "Right", "world_m": world.tolist()}]}
    one_line = tmp_path / "hand.jsonl"
    one_line.write_text(json.dumps(frame) + "\n")
    expected = load_hand_file(one_line)
    for name, text in (("pretty.json", json.dumps(frame, indent=2)), ("list.json", json.dumps([frame], indent=1))):
        (tmp_path / name).write_text(text + "\n")
        body = load_hand_file(tmp_path / name)
        assert np.array_equal(body.palm_m, expected.palm_m) and np.array_equal(body.bone_scale, expected.bone_scale)


def test_that_synth_takes_a_varied_hand_and_a_hand_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def synth(name: str, *extra: str) -> np.ndarray:
        out = tmp_path / f"{name}.jsonl"
        args = ["synth", "--shape", "line", "--seed", "2", "--out", str(out), "--truth", str(tmp_path / f"{name}.csv")]
        assert main([*args, *extra]) == 0
        hands = [f.hand for f in load_recording(out)[1] if f.hand is not None]
        return np.array([hand.world_m for hand in hands[:3]])

    model = synth("model")
    varied = synth("varied", "--hand-variation", "0.15")
    assert not np.allclose(model, varied)
    hand_file = tmp_path / "hand.jsonl"
    world = body_landmarks_m(varied_body(0.2, np.random.default_rng(5)), RELAXED)
    hand_file.write_text(json.dumps({"hands": [{"handedness": "Right", "world_m": world.tolist()}]}) + "\n")
    from_file = synth("file", "--hand", str(hand_file))
    assert not np.allclose(model, from_file) and not np.allclose(varied, from_file)
    assert main(["synth", "--shape", "line", "--out", str(tmp_path / "x.jsonl"), "--truth", str(tmp_path / "x.csv"),
                 "--hand", str(tmp_path / "missing.jsonl")]) == 2  # fmt: skip
    assert "--hand" in capsys.readouterr().err


@pytest.mark.skipif(THUMB_UP_MISSING is not None, reason=str(THUMB_UP_MISSING))
def test_that_a_hand_from_a_real_photo_builds_a_plausible_hand(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert main(["landmarks", str(THUMB_UP_PHOTO), "--json"]) == 0
    hand_file = tmp_path / "hand.jsonl"
    hand_file.write_text(capsys.readouterr().out)
    body = load_hand_file(hand_file)
    points = body_landmarks_m(body, OPEN_PALM)
    width_m = np.linalg.norm(points[5] - points[17])
    assert 0.04 < width_m < 0.11  # a human palm
    assert points[5, 0] > points[17, 0]  # the index knuckle on the thumb side (+x) of the right-hand frame
    assert np.all((body.bone_scale > 0.4) & (body.bone_scale < 2.0))
