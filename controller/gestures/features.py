"""The seed's 42 normalised landmark features, used by recorded data sets and trained models.

As in the seed thesis: the 21 image landmarks in pixels, moved to a bottom-left origin (y up),
centred on their mean and divided by the largest distance from that mean. That removes position
and size but keeps rotation and handedness, so pointing directions stay learnable. The features
are a similarity transform of the landmarks, so ``points_from_features`` gets the hand's shape back
(up to position and size) for the rule-based recogniser.
"""

from __future__ import annotations

import numpy as np

from controller.messages import LANDMARK_COUNT, FloatArray, HandObservation

FEATURE_COUNT = 2 * LANDMARK_COUNT
FEATURE_NAMES = tuple(f"{axis}{i}" for i in range(LANDMARK_COUNT) for axis in ("x", "y"))


def features_from_points(points_px: FloatArray) -> FloatArray:
    """42 features from (21, 2+) image points in pixels (x right, y down)."""
    xy = np.column_stack((points_px[:, 0], -points_px[:, 1]))  # bottom-left origin: y up
    centred = xy - xy.mean(axis=0)
    scale = float(np.max(np.linalg.norm(centred, axis=1)))
    if scale <= 0.0:
        raise ValueError("all landmarks coincide; no hand shape to describe")
    features: FloatArray = (centred / scale).reshape(-1)
    return features


def hand_features(hand: HandObservation, width_px: int, height_px: int) -> FloatArray:
    """42 features of one observed hand."""
    points = np.column_stack((hand.image[:, 0] * width_px, hand.image[:, 1] * height_px))
    return features_from_points(points)


def points_from_features(features: FloatArray) -> FloatArray:
    """(21, 2) points, x right and y down (image orientation), from 42 features."""
    values = np.asarray(features, dtype=np.float64)
    if values.shape != (FEATURE_COUNT,):
        raise ValueError(f"expected {FEATURE_COUNT} features, got shape {values.shape}")
    xy = values.reshape(LANDMARK_COUNT, 2)
    return np.column_stack((xy[:, 0], -xy[:, 1]))


def observation_from_features(features: FloatArray, handedness: str = "") -> HandObservation:
    """A HandObservation (1x1-pixel image units) whose shape is that of the features."""
    points = points_from_features(features)
    image = np.column_stack((points, np.zeros(LANDMARK_COUNT)))
    return HandObservation(handedness=handedness, score=1.0, image=image)
