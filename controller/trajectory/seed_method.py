"""The seed thesis's hand pose method, kept for comparison (../shared/notes/seed-method.md, thesis sec. 4.2).

Roll is the angle of the wrist -> middle-fingertip line to the vertical. On the landmarks centred,
un-rolled and scaled to a largest distance of 1, yaw is the squared orientation test (3x3
determinant) of the index MCP/PIP/DIP (middle finger when |roll| < 5 deg) divided by 1666, pitch the
squared vertical offset of the thumb tip from the index MCP/PIP midpoint divided by 31, both with
the part beyond +-90 deg cut to 10%. Depth is a difference of sizes: the first hand of the path is
the reference; each frame it is rotated by the current yaw/pitch/roll and its mean landmark
distance to the centre, minus the current hand's, is the depth. Nothing is metric: x and y are the
hand centre in image widths, depth is in image widths of size difference. That is the seed's
method, with its constants, not a fix of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.messages import FloatArray, HandObservation, HandPose, frozen_array
from controller.perception.camera import CameraModel

YAW_DIVISOR = 1666.0
PITCH_DIVISOR = 31.0
ROLL_DEADBAND_DEG = 5.0
PALM_FACING_CAMERA = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def _squash(value: float, divisor: float) -> float:
    """The seed's quadratic form: sign-flipped square over an empirical divisor, excess over 90 cut to 10%."""
    result = value * value / divisor if value < 0 else -value * value / divisor
    if result < -90.0:
        result = -90.0 - (result + 90.0) * 0.1
    elif result > 90.0:
        result = 90.0 + (result - 90.0) * 0.1
    return result


@dataclass(frozen=True, slots=True)
class SeedOrientation:
    roll_deg: float
    yaw_deg: float
    pitch_deg: float


def seed_orientation(points_px: FloatArray) -> SeedOrientation:
    """Roll, yaw and pitch (degrees) by the seed's tests on 21 pixel landmarks (y up, as the seed used)."""
    centre = points_px.mean(axis=0)
    theta = math.atan2(points_px[12, 0] - points_px[0, 0], points_px[12, 1] - points_px[0, 1])
    c, s = math.cos(theta), math.sin(theta)
    centred = points_px - centre
    unrolled = centred @ np.array([[c, -s], [s, c]]).T
    normalised = unrolled / np.max(np.linalg.norm(unrolled, axis=1))
    roll_deg = -math.degrees(theta)
    finger = (5, 6, 7) if abs(roll_deg) > ROLL_DEADBAND_DEG else (9, 10, 11)
    triangle = np.column_stack([np.ones(3), normalised[list(finger)]])
    yaw_deg = _squash(float(np.linalg.det(triangle)), YAW_DIVISOR)
    offset = (normalised[5, 1] + normalised[6, 1]) / 2.0 - normalised[4, 1]
    pitch_deg = _squash(float(offset), PITCH_DIVISOR)
    return SeedOrientation(roll_deg, yaw_deg, pitch_deg)


def _rotation(orientation: SeedOrientation) -> FloatArray:
    """The seed's R_X(pitch) R_Y(yaw) R_Z(roll)."""
    pitch, yaw, roll = (math.radians(a) for a in (orientation.pitch_deg, orientation.yaw_deg, orientation.roll_deg))
    rx = np.array([[1, 0, 0], [0, math.cos(pitch), math.sin(pitch)], [0, -math.sin(pitch), math.cos(pitch)]])
    ry = np.array([[math.cos(yaw), 0, -math.sin(yaw)], [0, 1, 0], [math.sin(yaw), 0, math.cos(yaw)]])
    rz = np.array([[math.cos(roll), -math.sin(roll), 0], [math.sin(roll), math.cos(roll), 0], [0, 0, 1]])
    return np.asarray(rx @ ry @ rz, dtype=np.float64)


class SeedPoseEstimator:
    """The seed's per-path state: the first hand seen is the depth reference. One estimator per path."""

    def __init__(self, camera: CameraModel) -> None:
        self.camera = camera
        self._reference_px: FloatArray | None = None

    def reset(self) -> None:
        """Forget the reference hand (a new path begins)."""
        self._reference_px = None

    def estimate(self, hand: HandObservation, t_s: float) -> HandPose:
        """Hand centre (x, y in image widths, camera axes) and size-difference depth, method "seed"."""
        width, height = self.camera.width_px, self.camera.height_px
        points = np.column_stack([hand.image[:, 0] * width, (1.0 - hand.image[:, 1]) * height])  # y up
        centred = points - points.mean(axis=0)
        if self._reference_px is None:
            self._reference_px = centred
        orientation = seed_orientation(points)
        reference = np.column_stack([self._reference_px, np.zeros(21)]) @ _rotation(orientation).T
        reference_size = float(np.mean(np.linalg.norm(reference[:, :2], axis=1)))
        current_size = float(np.mean(np.linalg.norm(centred, axis=1)))
        depth = (reference_size - current_size) / width
        centre_px = points.mean(axis=0)
        position = np.array([centre_px[0] / width, (height - centre_px[1]) / width, depth])
        tilt = _rotation(orientation).T @ PALM_FACING_CAMERA
        return HandPose(
            t_s=t_s, position_m=frozen_array(position, (3,)), rotation=frozen_array(tilt, (3, 3)), method="seed"
        )
