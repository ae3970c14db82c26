"""The palm's metric pose from one frame's image landmarks, by PnP against a metric hand.

The metric hand is the user's open hand, learned from MediaPipe's world landmarks over the open-palm
frames seen so far (palm_shape.py; one frame's world landmarks breathe by several per cent, which PnP
would turn into depth error), or the model hand's rigid palm (controller.hands.hand_model) until there
is one. Both have the model palm's length, scaled by
``hand_size_scale``, the user's hand relative to that model (`handpilot calibrate-hand`): a hand 10%
larger than assumed reads 10% nearer, everywhere alike, so the path keeps its shape.
"""

from __future__ import annotations

import cv2
import numpy as np

from controller.hands.hand_model import RIGID_PALM_INDICES, model_palm_m
from controller.messages import FloatArray, HandObservation, HandPose, frozen_array
from controller.perception.camera import CameraModel

MAX_REPROJECTION_FRACTION = 0.12  # RMS reprojection error beyond this share of the hand's image size: no pose
_IDENTITY = np.eye(3)  # PnP on rays: the intrinsics are already applied


def image_points_px(hand: HandObservation, camera: CameraModel) -> FloatArray:
    """The 21 landmarks in pixels of the camera's image."""
    return np.column_stack([hand.image[:, 0] * camera.width_px, hand.image[:, 1] * camera.height_px])


def image_rays(hand: HandObservation, camera: CameraModel) -> FloatArray:
    """The 21 landmarks' undistorted image directions (x/z, y/z): what PnP fits, free of the camera's intrinsics."""
    pixels = image_points_px(hand, camera)
    if not camera.distortion:
        return np.column_stack(
            [(pixels[:, 0] - camera.cx_px) / camera.fx_px, (pixels[:, 1] - camera.cy_px) / camera.fy_px]
        )
    distortion = np.asarray(camera.distortion, dtype=np.float64)
    undistorted = cv2.undistortPoints(pixels.reshape(-1, 1, 2), camera.matrix, distortion)
    return np.asarray(undistorted.reshape(-1, 2), dtype=np.float64)


def estimate_hand_pose(
    hand: HandObservation,
    camera: CameraModel,
    t_s: float,
    hand_size_scale: float = 1.0,
    object_m: FloatArray | None = None,
) -> HandPose | None:
    """The palm centre (camera frame, metres) and orientation, or None when PnP finds no plausible pose.

    ``object_m``: the metric hand to fit, in the hand frame with the palm centre at the origin: all 21
    landmarks (the user's open hand from ``OpenHandEstimator``, palm_shape.py) or the 6 rigid palm
    points (``RIGID_PALM_INDICES``); default the model hand's rigid palm.
    """
    hand_m = model_palm_m(hand.handedness) if object_m is None else np.asarray(object_m, dtype=np.float64)
    return solve_palm_pose(image_rays(hand, camera), hand_m, t_s, hand_size_scale)


def solve_palm_pose(
    rays: FloatArray, object_m: FloatArray, t_s: float, hand_size_scale: float = 1.0
) -> HandPose | None:
    """PnP of the metric hand ``object_m`` (21 landmarks, or the 6 rigid palm points) against the 21
    landmarks' rays (``image_rays``); None when no plausible pose fits. The pose keeps the rays.

    Rays that are not finite (undistorted with absurd coefficients) or span too little for OpenCV's SQPnP (a hand
    under about a pixel across, which it refuses with an assertion) give None too: no pose for that frame, never
    an error out of the reader (it ended a live feed, or ``handpilot trajectory`` with an internal error).
    """
    if not np.isfinite(rays).all():
        return None
    indices = list(range(len(rays))) if len(object_m) == len(rays) else list(RIGID_PALM_INDICES)
    image = np.ascontiguousarray(rays[indices], dtype=np.float64)
    scaled_m = np.ascontiguousarray(object_m * hand_size_scale, dtype=np.float64)
    try:
        ok, rvec, tvec = cv2.solvePnP(scaled_m, image, _IDENTITY, None, flags=cv2.SOLVEPNP_SQPNP)
        if not ok:
            return None
        rvec, tvec = cv2.solvePnPRefineLM(scaled_m, image, _IDENTITY, None, rvec, tvec)
        projected, _ = cv2.projectPoints(scaled_m, rvec, tvec, _IDENTITY, None)
    except cv2.error:  # (-215) point_coordinate_variance >= POINT_VARIANCE_THRESHOLD: a degenerate hand
        return None
    rotation = np.asarray(cv2.Rodrigues(rvec)[0], dtype=np.float64)
    centre_m = tvec.reshape(3)  # the object has the palm centre at its origin
    residual = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - image) ** 2, axis=1))))
    span = float(np.linalg.norm(rays.max(axis=0) - rays.min(axis=0)))
    if centre_m[2] <= 0 or residual > MAX_REPROJECTION_FRACTION * span:
        return None
    return HandPose(
        t_s=t_s,
        position_m=frozen_array(centre_m, (3,)),
        rotation=frozen_array(rotation, (3, 3)),  # the palm's axes are the hand frame's
        method="pnp",
        rays=frozen_array(rays, (-1, 2)),
    )
