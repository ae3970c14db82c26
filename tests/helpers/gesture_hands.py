"""Test hands: the kinematic model hand (controller.hands.hand_model) in chosen shapes, seen by a pinhole camera."""

from __future__ import annotations

import math

import numpy as np

from controller.gestures.examples import CURLED_DEG, finger_shape, hand_points_m
from controller.hands.hand_model import FINGERS, OK_SIGN, OPEN_PALM, HandShape
from controller.messages import FloatArray, HandFrame, HandObservation, frozen_array

WIDTH_PX, HEIGHT_PX, FOCAL_PX = 640, 480, 550.0
SHAPES: dict[str, tuple[HandShape, bool]] = {
    "open_palm": (OPEN_PALM, False),
    "ok": (OK_SIGN, False),
    "fist": finger_shape("", thumb_out=False),
    "thumb_only": finger_shape("", thumb_out=True),
    "index_only": finger_shape("index", thumb_out=False),
    "v_sign": finger_shape("index middle", thumb_out=False),
    "three": finger_shape("index middle ring", thumb_out=False),
    "four": finger_shape("index middle ring pinky", thumb_out=False),
    # an open palm whose thumb lies bent against the side of the index
    "open_thumb_in": (HandShape(OPEN_PALM.flex_deg, thumb_flex_deg=(15.0, 25.0, 15.0), thumb_abduction_deg=8.0), False),
    "shaka": finger_shape("pinky", thumb_out=True),
    # an open palm whose thumb, held out, bends a little at each joint, as a hand at ease holds it
    "open_thumb_bent": (
        HandShape(OPEN_PALM.flex_deg, thumb_flex_deg=(10.0, 10.0, 10.0), thumb_abduction_deg=45.0),
        False,
    ),
    # curled fingers, the thumb barely spread and a little bent: it lies up along the side of the fist
    "thumb_along": (
        HandShape({f: CURLED_DEG for f in FINGERS}, thumb_flex_deg=(10.0, 30.0, 20.0), thumb_abduction_deg=20.0),
        False,
    ),
}


def _rotation_z(angle_deg: float) -> FloatArray:
    a = math.radians(angle_deg)
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])


def observe(
    name: str,
    *,
    handedness: str = "Right",
    roll_deg: float = 0.0,
    distance_m: float = 0.5,
    centre_norm: tuple[float, float] = (0.5, 0.5),
    scale: float = 1.0,
    back_to_camera: bool = False,
    yaw_deg: float = 0.0,
) -> HandObservation:
    """The hand, palm (or back) to the camera, fingers rotated ``roll_deg`` clockwise from up in the image.

    ``yaw_deg`` then turns it about the camera's vertical axis (90: the palm seen edge-on).
    """
    points = hand_points_m(*SHAPES[name], scale, handedness)
    facing = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # fingers up, palm to the camera
    if back_to_camera:
        facing = facing @ np.diag([-1.0, 1.0, -1.0])
    y = math.radians(yaw_deg)
    yaw = np.array([[math.cos(y), 0.0, math.sin(y)], [0.0, 1.0, 0.0], [-math.sin(y), 0.0, math.cos(y)]])
    rotation = yaw @ _rotation_z(roll_deg) @ facing
    cx = centre_norm[0] * WIDTH_PX
    cy = centre_norm[1] * HEIGHT_PX
    camera = points @ rotation.T + np.array(
        [(cx - WIDTH_PX / 2) * distance_m / FOCAL_PX, (cy - HEIGHT_PX / 2) * distance_m / FOCAL_PX, distance_m]
    )
    u = FOCAL_PX * camera[:, 0] / camera[:, 2] + WIDTH_PX / 2
    v = FOCAL_PX * camera[:, 1] / camera[:, 2] + HEIGHT_PX / 2
    z = (camera[:, 2] - camera[0, 2]) * FOCAL_PX / distance_m / WIDTH_PX
    image = np.column_stack((u / WIDTH_PX, v / HEIGHT_PX, z))
    return HandObservation(handedness, 0.95, frozen_array(image), frozen_array(points @ rotation.T))


def frame(hand: HandObservation | None, t_s: float, index: int) -> HandFrame:
    return HandFrame(t_s, index, WIDTH_PX, HEIGHT_PX, () if hand is None else (hand,), source="test")
