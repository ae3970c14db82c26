"""The pinhole camera model every metric stage shares: intrinsics from the profile or a field of view."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.errors import UsageError
from controller.messages import FloatArray
from controller.profile import CameraProfile

MAX_ASPECT_CHANGE = 0.01  # calibrated intrinsics scale to an image of their aspect ratio, within this share


@dataclass(frozen=True, slots=True)
class CameraModel:
    """Pinhole intrinsics in pixels for an image of ``width_px`` x ``height_px`` (unmirrored)."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    distortion: tuple[float, ...] = ()

    @staticmethod
    def from_fov(width_px: int, height_px: int, horizontal_fov_deg: float) -> CameraModel:
        fx = (width_px / 2.0) / math.tan(math.radians(horizontal_fov_deg) / 2.0)
        return CameraModel(width_px, height_px, fx, fx, width_px / 2.0, height_px / 2.0)

    @staticmethod
    def from_profile(camera: CameraProfile, width_px: int | None = None, height_px: int | None = None) -> CameraModel:
        """The profile's camera, optionally for another image size (intrinsics scale with it).

        Calibrated intrinsics (fx_px..cy_px) scale only to a size of their own aspect ratio (within
        ``MAX_ASPECT_CHANGE``); another one is refused (UsageError): a camera that changes its aspect crops or bins its
        sensor, it does not stretch it, and the intrinsics scaled per axis read every ray 4/3 too long on y for a 4:3
        calibration on 16:9 frames (R2's F8). The field of view form (fx = fy from the width) has no such problem.
        """
        width = width_px or camera.width_px
        height = height_px or camera.height_px
        if camera.fx_px is None or camera.fy_px is None or camera.cx_px is None or camera.cy_px is None:
            return CameraModel.from_fov(width, height, camera.horizontal_fov_deg)
        sx, sy = width / camera.width_px, height / camera.height_px
        if abs(sx / sy - 1.0) > MAX_ASPECT_CHANGE:
            raise UsageError(
                f"the camera delivers {width}x{height} images, the profile's calibrated intrinsics (camera.fx_px,"
                f" fy_px, cx_px, cy_px) are for {camera.width_px}x{camera.height_px}, another aspect ratio: scaled to"
                " it they would read every path "
                + (f"x{sx / sy:.2f} too tall for its width" if sx > sy else f"x{sy / sx:.2f} too wide for its height"),
                f"calibrate at {width}x{height} (handpilot calibrate) and set camera.width_px {width}, height_px"
                f" {height}; or drop fx_px..cy_px to use camera.horizontal_fov_deg",
            )
        return CameraModel(
            width,
            height,
            camera.fx_px * sx,
            camera.fy_px * sy,
            camera.cx_px * sx,
            camera.cy_px * sy,
            tuple(camera.distortion),
        )

    @property
    def matrix(self) -> FloatArray:
        return np.array(
            [[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    @property
    def horizontal_fov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.width_px / 2.0) / self.fx_px))

    def project(self, points_m: FloatArray) -> FloatArray:
        """Camera-frame points (N, 3) to pixel coordinates (N, 2); no distortion applied."""
        z = points_m[:, 2:3]
        return np.hstack(
            [self.fx_px * points_m[:, 0:1] / z + self.cx_px, self.fy_px * points_m[:, 1:2] / z + self.cy_px]
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "width_px": self.width_px,
            "height_px": self.height_px,
            "fx_px": self.fx_px,
            "fy_px": self.fy_px,
            "cx_px": self.cx_px,
            "cy_px": self.cy_px,
            "distortion": list(self.distortion),
        }

    @staticmethod
    def from_json(data: dict[str, Any]) -> CameraModel:
        return CameraModel(
            int(data["width_px"]),
            int(data["height_px"]),
            float(data["fx_px"]),
            float(data["fy_px"]),
            float(data["cx_px"]),
            float(data["cy_px"]),
            tuple(float(d) for d in data.get("distortion", ())),
        )
