"""Camera intrinsics from a chessboard filmed at several angles (OpenCV's calibrateCamera).

``handpilot calibrate VIDEO --board 9x6 --square-mm 25`` prints the profile's ``camera`` section.
The board size counts inner corners (where four squares meet), columns x rows, as OpenCV does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.errors import UsageError
from controller.perception.camera import CameraModel
from controller.perception.quiet import native_stderr_silenced
from controller.perception.sources import open_source, parse_source
from controller.report.progress import with_progress

MIN_VIEWS = 5
MIN_SQUARE_PX = 6  # a square narrower than this is found by no detector (OpenCV's asserts under about 3)


@dataclass(frozen=True, slots=True)
class Calibration:
    """The fitted camera and how well it fits."""

    camera: CameraModel
    rms_reprojection_px: float
    views_used: int
    frames_read: int
    frames_with_board: int

    def profile_yaml(self) -> str:
        """The profile's ``camera`` section for these intrinsics."""
        c = self.camera
        distortion = ", ".join(f"{d:.6g}" for d in c.distortion)
        return "\n".join(
            [
                f"# handpilot calibrate: {self.views_used} views, RMS reprojection error {self.rms_reprojection_px:.3f} px",
                "camera:",
                f"  width_px: {c.width_px}",
                f"  height_px: {c.height_px}",
                f"  fx_px: {c.fx_px:.3f}",
                f"  fy_px: {c.fy_px:.3f}",
                f"  cx_px: {c.cx_px:.3f}",
                f"  cy_px: {c.cy_px:.3f}",
                f"  distortion: [{distortion}]",
                f"  horizontal_fov_deg: {c.horizontal_fov_deg:.2f}   # implied by fx_px; used only without intrinsics",
            ]
        )


def board_points_m(columns: int, rows: int, square_m: float) -> np.ndarray:
    """The inner corners on the board's plane (z = 0), metres, in OpenCV's corner order."""
    grid = np.zeros((rows * columns, 3), np.float32)
    grid[:, :2] = np.mgrid[0:columns, 0:rows].T.reshape(-1, 2) * square_m
    return grid


def calibrate(
    source_spec: str, columns: int, rows: int, square_m: float, max_views: int = 30, detect_width_px: int = 960
) -> Calibration:
    """Find the board in the frames of a video or image folder, then fit intrinsics and distortion.

    Frames are searched at most ``detect_width_px`` wide (for speed) and the corners refined at full
    size; ``max_views`` boards, spread evenly over the frames where one was found, enter the fit.
    """
    import cv2

    if columns < 2 or rows < 2 or not (math.isfinite(square_m) and square_m > 0):  # nan is no size either
        raise UsageError(
            "the board needs at least 2x2 inner corners and a positive square size",
            "--board counts inner corners (e.g. 9x6), --square-mm is the side of one square (e.g. 25)",
        )
    spec = parse_source(source_spec)
    if spec.kind not in ("video", "images"):
        raise UsageError(f"{source_spec}: calibrate reads a video or a folder of images", "e.g. chessboard.mp4")
    found: list[np.ndarray] = []
    size: tuple[int, int] | None = None
    frames_read = 0
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)
    with native_stderr_silenced(), open_source(spec) as source:  # FFmpeg's own words on a damaged file: ours say it
        # The board search takes about 0.1 s a frame where none is found: a minute's video, minutes.
        for frame in with_progress(source, source.expected_frames, source.name):
            frames_read += 1
            gray = cv2.cvtColor(frame.image_bgr, cv2.COLOR_BGR2GRAY)
            height, width = gray.shape
            if size is None:
                size = (width, height)
                short, long = sorted((columns + 1, rows + 1))  # squares along the board's sides, either way up
                if min(width, height) < MIN_SQUARE_PX * short or max(width, height) < MIN_SQUARE_PX * long:
                    raise UsageError(
                        f"{frame.source}: {width}x{height} px is too small to hold a {columns}x{rows} board "
                        f"(at least {MIN_SQUARE_PX * long}x{MIN_SQUARE_PX * short} px: {MIN_SQUARE_PX} px a square)",
                        "film the board so that it fills much of the picture, at the camera's own resolution",
                    )
            elif size != (width, height):
                raise UsageError(
                    f"{frame.source}: image size {width}x{height} differs from the first {size[0]}x{size[1]}",
                    "calibrate one camera at one resolution at a time",
                )
            scale = min(1.0, detect_width_px / width)
            small = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) if scale < 1.0 else gray
            ok, corners = cv2.findChessboardCorners(
                small, (columns, rows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
            )
            if not ok:
                continue
            corners = cv2.cornerSubPix(gray, corners / scale, (11, 11), (-1, -1), criteria)
            found.append(corners.astype(np.float32))
    if size is None or len(found) < MIN_VIEWS:
        raise UsageError(
            f"{source_spec}: the {columns}x{rows} board was found in {len(found)} of {frames_read} frames "
            f"(at least {MIN_VIEWS} needed)",
            "--board counts INNER corners (a board of 10x7 squares has 9x6); film the whole board, sharp, "
            "from several angles",
        )
    chosen = [found[int(i)] for i in np.linspace(0, len(found) - 1, min(max_views, len(found)))]
    objects = [board_points_m(columns, rows, square_m)] * len(chosen)
    rms, matrix, distortion, _, _ = cv2.calibrateCamera(objects, chosen, size, None, None)
    camera = CameraModel(
        size[0],
        size[1],
        float(matrix[0, 0]),
        float(matrix[1, 1]),
        float(matrix[0, 2]),
        float(matrix[1, 2]),
        tuple(float(d) for d in np.ravel(distortion)),
    )
    return Calibration(camera, float(rms), len(chosen), frames_read, len(found))
