"""`handpilot calibrate` recovers the intrinsics of a camera that filmed a chessboard."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from terminal import run_on_a_terminal

from controller.cli import main
from controller.errors import UsageError
from controller.perception.calibration import calibrate

COLUMNS, ROWS = 7, 5  # inner corners
SQUARE_M = 0.03
SQUARE_PX = 60
MARGIN_PX = 60
FX_PX, CX_PX, CY_PX = 600.0, 322.0, 236.0


def _rotation(rx_deg: float, ry_deg: float) -> np.ndarray:
    rotation, _ = cv2.Rodrigues(np.array([math.radians(rx_deg), math.radians(ry_deg), 0.0]))
    return np.asarray(rotation)


def _film_board(folder: Path) -> None:
    """Images of a flat chessboard seen by a known pinhole camera from eight poses."""
    squares_x, squares_y = COLUMNS + 1, ROWS + 1
    texture = np.full((squares_y * SQUARE_PX + 2 * MARGIN_PX, squares_x * SQUARE_PX + 2 * MARGIN_PX), 255, np.uint8)
    for i in range(squares_y):
        for j in range(squares_x):
            if (i + j) % 2 == 0:
                y0, x0 = MARGIN_PX + i * SQUARE_PX, MARGIN_PX + j * SQUARE_PX
                texture[y0 : y0 + SQUARE_PX, x0 : x0 + SQUARE_PX] = 0
    origin_px = MARGIN_PX + SQUARE_PX  # the first inner corner
    metres_per_px = SQUARE_M / SQUARE_PX
    texture_to_board = np.array(
        [[metres_per_px, 0, -origin_px * metres_per_px], [0, metres_per_px, -origin_px * metres_per_px], [0, 0, 1]]
    )
    camera = np.array([[FX_PX, 0, CX_PX], [0, FX_PX, CY_PX], [0, 0, 1]])
    poses = [(-30, 0), (30, 0), (0, -30), (0, 30), (25, 25), (-25, -25), (25, -25), (-25, 25), (10, -5), (0, 0)]
    for number, (rx, ry) in enumerate(poses):
        rotation = _rotation(rx, ry)
        centre_m = np.array([COLUMNS - 1, ROWS - 1, 0.0]) * SQUARE_M / 2
        translation = np.array([0.02 * (number % 3 - 1), 0.015 * (number % 2), 0.55]) - rotation @ centre_m
        board_to_image = camera @ np.column_stack([rotation[:, 0], rotation[:, 1], translation])
        homography = board_to_image @ texture_to_board
        image = cv2.warpPerspective(texture, homography, (640, 480), flags=cv2.INTER_AREA, borderValue=200)
        cv2.imwrite(str(folder / f"view{number:02d}.png"), cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))


def test_that_calibration_recovers_the_focal_length_and_principal_point(tmp_path: Path) -> None:
    _film_board(tmp_path)
    result = calibrate(str(tmp_path), COLUMNS, ROWS, SQUARE_M)
    assert result.views_used == 10 and result.frames_with_board == 10
    camera = result.camera
    assert (camera.width_px, camera.height_px) == (640, 480)
    assert camera.fx_px == pytest.approx(FX_PX, rel=0.02) and camera.fy_px == pytest.approx(FX_PX, rel=0.02)
    assert camera.cx_px == pytest.approx(CX_PX, abs=6.0) and camera.cy_px == pytest.approx(CY_PX, abs=6.0)
    assert result.rms_reprojection_px < 0.5


def test_that_calibrate_prints_a_camera_section_and_refuses_a_wrong_board(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _film_board(tmp_path)
    assert main(["calibrate", str(tmp_path), "--board", f"{COLUMNS}x{ROWS}", "--square-mm", "30"]) == 0
    out = capsys.readouterr().out
    assert "camera:" in out and "fx_px:" in out and "distortion: [" in out
    with pytest.raises(UsageError, match="found in 0 of 10"):
        calibrate(str(tmp_path), 9, 6, SQUARE_M)
    with pytest.raises(SystemExit) as exited:  # argparse's own usage error
        main(["calibrate", str(tmp_path), "--board", "nine", "--square-mm", "30"])
    assert exited.value.code == 2
    assert "COLUMNSxROWS" in capsys.readouterr().err


@pytest.mark.parametrize("size_px", [(1, 1), (8, 8), (41, 300)])
def test_that_a_picture_too_small_to_hold_the_board_is_refused_by_its_size(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], size_px: tuple[int, int]
) -> None:
    """A 1x1 PNG was an internal error: OpenCV's adaptiveThreshold asserts on a picture a few pixels wide."""
    width, height = size_px
    assert cv2.imwrite(str(tmp_path / "tiny.png"), np.full((height, width, 3), 128, np.uint8))
    assert main(["calibrate", str(tmp_path / "tiny.png"), "--board", "9x6", "--square-mm", "25"]) == 2
    err = capsys.readouterr().err
    assert f"{width}x{height} px is too small to hold a 9x6 board (at least 60x42 px" in err, err
    assert "internal error" not in err and "hint:" in err


def test_that_calibrate_shows_its_progress_on_a_terminal(tmp_path: Path) -> None:
    """The board search costs about 0.1 s a frame without a board: a minute's video ran for minutes, silent."""
    _film_board(tmp_path)
    done, shown = run_on_a_terminal(["calibrate", str(tmp_path), "--board", f"{COLUMNS}x{ROWS}", "--square-mm", "30"])
    assert done.returncode == 0 and b"camera:" in done.stdout
    assert f"{tmp_path}: 10/10 (100%)".encode() in shown, shown
