"""A still image read again in transformed copies, the landmarks mapped back (issue 17, stills only).

MediaPipe places landmarks differently when the same hand is seen upright or larger; on a photo it
is unsure of (a thumb drawn as the index, a fist drawn open) another view sometimes reads it right.
Each view is an affine copy of the image built from the first reading's hand: ``upright`` turns the
image about the hand's centre so that the wrist -> middle-knuckle axis points up; ``crop`` is a
square about the hand (``CROP_SIDE`` times its landmarks' longer extent) scaled to ``CROP_PX``;
``upright-crop`` does both; ``wide`` is the crop squeezed along the image's y axis (``ASPECT_SQUEEZE``),
the hand seen wider than the photo shows it. The hand found in a view is mapped back to the original image (image
points by the inverse affine, MediaPipe's z by its scale, world points turned and stretched back), so that what
reads it (direction-bound poses included) sees the original image's hand. Video and the live daemon
never use this: it costs a landmarker pass (two with the mirror ensemble) per view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from controller.messages import HandObservation, frozen_array
from controller.perception.landmarker import Landmarker

View = Literal["upright", "crop", "upright-crop", "wide"]  # classify --augment reads "wide" (AUGMENT_VIEWS)
VIEWS: tuple[View, ...] = ("upright", "crop", "upright-crop", "wide")
CROP_SIDE = 2.0  # the crop's side, in the hand's longer landmark extent (MediaPipe's own ROI is about 2x)
CROP_PX = 256  # the crop's side in pixels (the landmark model reads 224 px)
WRIST, MIDDLE_MCP = 0, 9
# ``wide``: the crop with the image squeezed along its y axis by this factor (a 4:3 photo squeezed
# square, or 16:9 shown 4:3, undone): MediaPipe draws a hand that looks too tall (a raised thumb drawn
# as a pointing index) right when it looks wider (docs/gesture-eval.md; 0.65 and 0.85 read the same).
ASPECT_SQUEEZE = 0.75


@dataclass(frozen=True)
class ViewTransform:
    """An affine map from the original image's pixels to a view's, and the view's size."""

    matrix: np.ndarray  # (2, 3): view_px = matrix @ (x, y, 1)
    size_px: tuple[int, int]  # width, height

    @property
    def scale(self) -> float:
        return float(math.hypot(self.matrix[0, 0], self.matrix[1, 0]))

    def world_back(self) -> np.ndarray:
        """The (2, 2) map of a world landmark's x, y from the view's axes back to the image's (the turn, and any squeeze, undone)."""
        linear = self.matrix[:, :2]
        inverse: np.ndarray = np.linalg.inv(linear) * math.sqrt(abs(float(np.linalg.det(linear))))
        return inverse

    @property
    def angle_rad(self) -> float:
        return float(math.atan2(self.matrix[1, 0], self.matrix[0, 0]))


def view_transform(view: View, hand: HandObservation, width_px: int, height_px: int) -> ViewTransform:
    """The affine copy ``view`` of a ``width_px`` x ``height_px`` image, built from ``hand``'s landmarks."""
    points = np.asarray(hand.image)[:, :2] * (width_px, height_px)
    low, high = points.min(axis=0), points.max(axis=0)
    centre = (low + high) / 2.0
    angle = 0.0  # the turn, radians, applied to the image (positive: image x towards image y)
    if view in ("upright", "upright-crop"):
        axis = points[MIDDLE_MCP] - points[WRIST]
        if float(np.hypot(*axis)) > 0.0:
            angle = -math.pi / 2.0 - math.atan2(float(axis[1]), float(axis[0]))  # axis to (0, -1): up
    if view != "upright":
        side = CROP_SIDE * float(max(high - low))
        scale = CROP_PX / max(side, 1.0)
        size = (CROP_PX, CROP_PX)
    else:
        scale = 1.0
        size = (width_px, height_px)
    cos, sin = math.cos(angle) * scale, math.sin(angle) * scale
    rotation = np.array([[cos, -sin], [sin, cos]])
    if view == "wide":  # no turn: the squeeze undoes a stretch along the image's own axis
        rotation = np.diag((1.0, ASPECT_SQUEEZE)) @ rotation
    target = np.array(size, dtype=float) / 2.0 if view != "upright" else centre
    offset = target - rotation @ centre
    return ViewTransform(np.column_stack((rotation, offset)), size)


def view_image(image_bgr: np.ndarray, transform: ViewTransform) -> np.ndarray:
    """The view's image: the original warped by ``transform``, the outside filled by its edge pixels.

    (A black outside was measured on two perturbations: mixed, docs/gesture-eval.md.)"""
    import cv2

    interpolation = cv2.INTER_AREA if transform.scale < 1.0 else cv2.INTER_LINEAR
    return cv2.warpAffine(
        image_bgr, transform.matrix, transform.size_px, flags=interpolation, borderMode=cv2.BORDER_REPLICATE
    )


def mapped_back(hand: HandObservation, transform: ViewTransform, width_px: int, height_px: int) -> HandObservation:
    """A hand found in the view, in the original image's normalised coordinates (and world axes)."""
    view_w, view_h = transform.size_px
    view_px = np.asarray(hand.image)[:, :2] * (view_w, view_h)
    linear, offset = transform.matrix[:, :2], transform.matrix[:, 2]
    original_px = (view_px - offset) @ np.linalg.inv(linear).T
    image = np.empty((len(view_px), 3))
    image[:, 0] = original_px[:, 0] / width_px
    image[:, 1] = original_px[:, 1] / height_px
    image[:, 2] = np.asarray(hand.image)[:, 2] * view_w / (transform.scale * width_px)  # z has x's scale
    world = None
    if hand.world_m is not None:
        world = np.array(hand.world_m)
        world[:, :2] = world[:, :2] @ transform.world_back().T
    return HandObservation(
        hand.handedness, hand.score, frozen_array(image), None if world is None else frozen_array(world)
    )


def _nearest(hands: tuple[HandObservation, ...], to: HandObservation) -> HandObservation | None:
    """The hand whose landmark centre lies nearest ``to``'s, if it lies within ``to``'s landmark box."""
    centre = to.image[:, :2].mean(axis=0)
    low, high = to.image[:, :2].min(axis=0), to.image[:, :2].max(axis=0)
    inside = [
        h for h in hands if np.all(low <= h.image[:, :2].mean(axis=0)) and np.all(h.image[:, :2].mean(axis=0) <= high)
    ]
    if not inside:
        return None
    return min(inside, key=lambda h: float(np.hypot(*(h.image[:, :2].mean(axis=0) - centre))))


def reread(
    landmarker: Landmarker, image_bgr: np.ndarray, hand: HandObservation, views: tuple[View, ...]
) -> list[tuple[View, HandObservation]]:
    """``hand`` (found in ``image_bgr``) read again in each of ``views``; a view that loses it gives nothing."""
    height, width = image_bgr.shape[:2]
    out = []
    for view in views:
        transform = view_transform(view, hand, width, height)
        frame = landmarker.detect(view_image(image_bgr, transform), 0.0)
        found = _nearest(tuple(mapped_back(h, transform, width, height) for h in frame.hands), hand)
        if found is not None:
            out.append((view, found))
    return out
