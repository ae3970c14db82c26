"""A still image read again squeezed wider, the landmarks mapped back (issue 17, stills only).

MediaPipe draws a hand that looks too tall (a stretched thumbs-up drawn as a pointing index, as a
photo squeezed square from a landscape frame shows it) right when it looks wider. The ``wide`` view is
an affine copy of the image built from the first reading's hand: a square about the hand
(``CROP_SIDE`` times its landmarks' longer extent) scaled to ``CROP_PX`` and squeezed along the
image's y axis by ``ASPECT_SQUEEZE``. The hand found in the view is mapped back to the original image
(image points by the inverse affine, MediaPipe's z by the x scale, world x, y stretched back), so that
what reads it (direction-bound poses included) sees the original image's hand. Video and the live
daemon never use this: it costs a landmarker pass (two with the mirror ensemble).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.messages import HandObservation, frozen_array
from controller.perception.landmarker import Landmarker

WIDE = "wide"  # the view's name in ``classify --json``'s ``reads``
CROP_SIDE = 2.0  # the square's side, in the hand's longer landmark extent (MediaPipe's own ROI is about 2x)
CROP_PX = 256  # the view's side in pixels (the landmark model reads 224 px)
# The squeeze along the image's y axis (a 4:3 photo squeezed square, or 16:9 shown 4:3, undone):
# MediaPipe draws a hand that looks too tall (a raised thumb drawn as a pointing index) right when it
# looks wider (docs/gesture-eval.md; 0.65 and 0.85 read the same).
ASPECT_SQUEEZE = 0.75


@dataclass(frozen=True)
class ViewTransform:
    """The affine map from the original image's pixels to the view's, and the view's size."""

    matrix: np.ndarray  # (2, 3): view_px = matrix @ (x, y, 1)
    size_px: tuple[int, int]  # width, height

    @property
    def scale(self) -> float:
        """The view's pixels per original pixel along x (y has ``ASPECT_SQUEEZE`` times as many)."""
        return float(self.matrix[0, 0])


def wide_transform(hand: HandObservation, width_px: int, height_px: int) -> ViewTransform:
    """The ``wide`` view of a ``width_px`` x ``height_px`` image, built from ``hand``'s landmarks."""
    points = np.asarray(hand.image)[:, :2] * (width_px, height_px)
    low, high = points.min(axis=0), points.max(axis=0)
    centre = (low + high) / 2.0
    scale = CROP_PX / max(CROP_SIDE * float(max(high - low)), 1.0)
    linear = np.diag((scale, scale * ASPECT_SQUEEZE))
    offset = np.full(2, CROP_PX / 2.0) - linear @ centre
    return ViewTransform(np.column_stack((linear, offset)), (CROP_PX, CROP_PX))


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
    if hand.world_m is not None:  # the squeeze undone at the hand's size: x by sqrt(q), y by 1 / sqrt(q)
        world = np.array(hand.world_m)
        world[:, :2] *= (math.sqrt(ASPECT_SQUEEZE), 1.0 / math.sqrt(ASPECT_SQUEEZE))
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


def reread(landmarker: Landmarker, image_bgr: np.ndarray, hand: HandObservation) -> HandObservation | None:
    """``hand`` (found in ``image_bgr``) read again in the ``wide`` view; None when the view loses it."""
    height, width = image_bgr.shape[:2]
    transform = wide_transform(hand, width, height)
    frame = landmarker.detect(view_image(image_bgr, transform), 0.0)
    return _nearest(tuple(mapped_back(h, transform, width, height) for h in frame.hands), hand)
