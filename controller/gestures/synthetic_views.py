"""Labelled synthetic hands seen from any direction: the training data of the shipped pose prior.

Each sample is the kinematic model hand (controller.hands.hand_model) with randomised joint angles,
proportions, thumb, hand side and size, turned to a uniformly random 3-D orientation (palm, back,
side or fingers towards the camera, any roll), projected by a pinhole camera at 0.3-0.9 m and given
pixel noise. Its label is the hand's *family*: ``open`` (four fingers extended), ``fist`` (four
curled), ``point`` (index only) or ``other`` (any other pattern, or a finger half bent). Nothing
here comes from a recorded data set; the same seed gives the same samples.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from controller.gestures.examples import hand_points_m
from controller.hands.hand_model import FINGERS, HandShape
from controller.messages import FloatArray

FAMILIES = ("open", "fist", "point", "other")
_PATTERNS = {
    "open": (True, True, True, True),
    "fist": (False, False, False, False),
    "point": (True, False, False, False),
}
_OTHER_PATTERNS = (
    (True, True, False, False),
    (True, True, True, False),
    (False, True, True, True),
    (False, False, False, True),
    (True, False, False, True),
    (False, True, False, False),
)
# Joint flexion ranges (MCP, PIP, DIP) in degrees; "half" is neither extended nor curled.
_EXTENDED_DEG = ((-15.0, 35.0), (0.0, 25.0), (0.0, 20.0))
_CURLED_DEG = ((45.0, 100.0), (65.0, 115.0), (25.0, 85.0))
_HALF_DEG = ((20.0, 45.0), (35.0, 60.0), (20.0, 45.0))
FOCAL_PX = 600.0
HALF_BENT_SHARE = 0.4  # of the "other" hands: a main pattern with one finger half bent


def _flex(rng: np.random.Generator, ranges: tuple[tuple[float, float], ...]) -> tuple[float, float, float]:
    mcp, pip, dip = (float(rng.uniform(lo, hi)) for lo, hi in ranges)
    return mcp, pip, dip


def sample_family(rng: np.random.Generator, half_bent_share: float = HALF_BENT_SHARE) -> tuple[str, HandShape, bool]:
    """A random family, a hand shape of it and whether the thumb is tucked across the palm."""
    roll = rng.random()
    family = FAMILIES[min(int(roll / 0.26), 3)]  # open, fist, point 26% each; other 22%
    half: int | None = None
    if family == "other":
        pattern = _OTHER_PATTERNS[int(rng.integers(len(_OTHER_PATTERNS)))]
        if rng.random() < half_bent_share:  # one finger half bent makes any pattern "other"
            half = int(rng.integers(4))
            pattern = _PATTERNS[FAMILIES[int(rng.integers(3))]]
    else:
        pattern = _PATTERNS[family]
    flex = {}
    for number, (finger, extended) in enumerate(zip(FINGERS, pattern, strict=True)):
        ranges = _HALF_DEG if number == half else (_EXTENDED_DEG if extended else _CURLED_DEG)
        flex[finger] = _flex(rng, ranges)
    shape = HandShape(
        flex,
        thumb_flex_deg=_flex(rng, ((0.0, 30.0), (0.0, 30.0), (0.0, 30.0))),
        thumb_abduction_deg=float(rng.uniform(10.0, 75.0)),
    )
    return family, shape, bool(rng.random() < 0.4)


def sample_view(rng: np.random.Generator, half_bent_share: float = HALF_BENT_SHARE) -> tuple[str, FloatArray]:
    """One labelled sample: its family and its (21, 2) image points in pixels."""
    family, shape, tucked = sample_family(rng, half_bent_share)
    handedness = "Right" if rng.random() < 0.5 else "Left"
    points = hand_points_m(shape, tucked, float(rng.uniform(0.85, 1.15)), handedness)
    points = points * rng.uniform(0.93, 1.07, size=(1, 3))  # proportions differ between people
    rotation = Rotation.random(random_state=int(rng.integers(2**31))).as_matrix()
    camera = points @ rotation.T + np.array([0.0, 0.0, rng.uniform(0.3, 0.9)])
    image_px: FloatArray = FOCAL_PX * camera[:, :2] / camera[:, 2:3]
    image_px = image_px + rng.normal(0.0, rng.uniform(0.5, 3.0), size=image_px.shape)
    return family, image_px


def sample_views(
    count: int, seed: int = 0, half_bent_share: float = HALF_BENT_SHARE
) -> tuple[list[str], list[FloatArray]]:
    """``count`` labelled samples (families, image points in pixels), reproducible from ``seed``."""
    rng = np.random.default_rng(seed)
    families, points = [], []
    for _ in range(count):
        family, image_px = sample_view(rng, half_bent_share)
        families.append(family)
        points.append(image_px)
    return families, points


def in_between_views(count: int, seed: int = 0) -> list[FloatArray]:
    """``count`` hands with one finger half bent (image points in pixels): no pose should be named."""
    rng = np.random.default_rng(seed)
    points: list[FloatArray] = []
    while len(points) < count:
        family, image_px = sample_view(rng, half_bent_share=1.0)
        if family == "other":
            points.append(image_px)
    return points


def turned_view(
    world_m: FloatArray, yaw_deg: float, distance_m: float = 0.5, pitch_deg: float = 0.0, roll_deg: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """A real hand's 3-D landmarks turned in 3-D, as a pinhole camera sees them.

    ``world_m`` is MediaPipe's metric world reading of one hand (about its centre; x right, y down, z
    away from the camera, as the image's axes). The hand is turned ``yaw_deg`` about the camera's
    vertical axis (seen from its side, edge-on at 90 degrees), then ``pitch_deg`` about the horizontal
    one (its top away from the camera for positive angles), then ``roll_deg`` in the image plane. Returns
    the view's (21, 2) image points in pixels (``FOCAL_PX``, the camera ``distance_m`` in front of the
    hand) and the turned 3-D landmarks: a real hand seen from another side, without making up its shape.
    """
    a, b, c = np.radians(yaw_deg), np.radians(pitch_deg), np.radians(roll_deg)
    yaw = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    pitch = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(b), np.sin(b)], [0.0, -np.sin(b), np.cos(b)]])
    roll = np.array([[np.cos(c), -np.sin(c), 0.0], [np.sin(c), np.cos(c), 0.0], [0.0, 0.0, 1.0]])
    turned: FloatArray = np.asarray(world_m, dtype=np.float64) @ (roll @ pitch @ yaw).T
    depth = turned[:, 2:3] + distance_m
    image_px: FloatArray = FOCAL_PX * turned[:, :2] / depth
    return image_px, turned
