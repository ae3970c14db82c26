"""Synthetic training hands: random people, finger states and views, with known finger labels.

The shipped finger-state model is learned only from these hands, never from the real evaluation
data. Each sample is a kinematic hand (adult proportions varied per "person": overall size, palm
shape and finger lengths), a finger pattern (each finger clearly extended or clearly curled, with
its joint angles drawn from anatomical ranges), an occasional OK sign (thumb tip on the index tip),
and a random view: palm or back towards the camera, tilted up to ~75 degrees, any roll, a left or
right hand, at 0.25-1.2 m, projected through a pinhole camera with landmark noise. Labels come from
the joint angles, so they are exact by construction.

Hand frame (metres): origin at the wrist, +y from the wrist to the fingers, +z the palm normal (the
side the palm faces, where fingers curl to), +x towards the thumb of a right hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controller.messages import FloatArray

BoolArray = NDArray[np.bool_]

_MCP_M = np.array([[0.030, 0.086, 0.0], [0.008, 0.090, 0.0], [-0.013, 0.084, 0.0], [-0.032, 0.073, 0.0]])
_SPLAY_DEG = np.array([7.0, 0.0, -6.0, -13.0])
_PHALANX_M = np.array([[0.041, 0.024, 0.020], [0.046, 0.028, 0.022], [0.043, 0.026, 0.021], [0.033, 0.019, 0.018]])
_THUMB_CMC_M = np.array([0.025, 0.022, 0.004])
_THUMB_M = np.array([0.042, 0.032, 0.026])  # metacarpal, proximal, distal


@dataclass(frozen=True, slots=True)
class SyntheticSet:
    """Projected hands (N, 21, 2) in pixels (x right, y down), their finger labels (N, 5) and OK flags."""

    points_px: FloatArray
    extended: BoolArray
    ok_sign: BoolArray


def _unit(v: FloatArray) -> FloatArray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def _rotation(axis: FloatArray, angle_rad: float) -> FloatArray:
    """Rodrigues rotation matrix about ``axis``."""
    a = _unit(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    rotation: FloatArray = np.eye(3) + np.sin(angle_rad) * k + (1 - np.cos(angle_rad)) * (k @ k)
    return rotation


def _chain(
    base: FloatArray, direction: FloatArray, bend: FloatArray, lengths: FloatArray, flex_deg: FloatArray
) -> FloatArray:
    """Joint positions of a planar chain starting along ``direction`` and flexing towards ``bend``."""
    out = []
    point, angle = base, 0.0
    for length, flex in zip(lengths, flex_deg, strict=True):
        angle += np.radians(flex)
        point = point + length * (np.cos(angle) * direction + np.sin(angle) * bend)
        out.append(point)
    return np.array(out)


def _two_link(base: FloatArray, target: FloatArray, a: float, b: float, hint: FloatArray) -> FloatArray:
    """Middle joint and end of a two-link chain from ``base`` reaching for ``target``."""
    offset = target - base
    d = float(np.clip(np.linalg.norm(offset), abs(a - b) + 1e-6, a + b - 1e-6))
    u = _unit(offset)
    p = _unit(hint - float(hint @ u) * u)
    alpha = np.arccos(np.clip((a * a + d * d - b * b) / (2 * a * d), -1.0, 1.0))
    joint = base + a * (np.cos(alpha) * u + np.sin(alpha) * p)
    return np.array([joint, joint + b * _unit(base + d * u - joint)])


def _finger_angles(rng: np.random.Generator, extended: bool) -> FloatArray:
    """(MCP, PIP, DIP) flexion in degrees: clearly straight, or clearly curled."""
    if extended:
        return np.array([rng.uniform(-20, 90), rng.uniform(-5, 25), rng.uniform(-5, 20)])
    pip = rng.uniform(65, 110)
    return np.array([rng.uniform(30, 95), pip, rng.uniform(0.4, 0.9) * pip])


def synthetic_hand_m(rng: np.random.Generator, extended: tuple[bool, ...], ok_sign: bool) -> FloatArray:
    """One random person's right hand (21, 3) in the hand frame with the given finger states."""
    size = rng.uniform(0.82, 1.18)
    palm = _MCP_M * np.array([rng.uniform(0.88, 1.12), rng.uniform(0.9, 1.1), 1.0])
    palm = palm + rng.normal(0, 0.002, palm.shape)
    palm[:, 2] += np.array([0.0, 0.002, 0.004, 0.008]) * rng.uniform(0, 2)  # palm arch
    points = np.zeros((21, 3))
    spread = rng.uniform(-4, 10)  # how far the fingers fan out, degrees
    for f in range(4):
        splay = np.radians(_SPLAY_DEG[f] * (1 + spread / 10) + rng.normal(0, 3))
        direction = np.array([np.sin(splay), np.cos(splay), 0.0])
        lengths = _PHALANX_M[f] * rng.uniform(0.9, 1.1)
        base = 5 + 4 * f
        points[base] = palm[f]
        if ok_sign and f == 0:
            angles = np.array([rng.uniform(25, 60), rng.uniform(35, 80), rng.uniform(15, 50)])
        else:
            angles = _finger_angles(rng, extended[f + 1])
        points[base + 1 : base + 4] = _chain(palm[f], direction, np.array([0, 0, 1.0]), lengths, angles)
    cmc = _THUMB_CMC_M + rng.normal(0, 0.002, 3)
    thumb = _THUMB_M * rng.uniform(0.9, 1.1)
    points[1] = cmc
    if ok_sign:
        target = points[8] + rng.normal(0, 0.004, 3)
        toward = _unit(_unit(target - cmc) + np.array([0.5, -0.1, 0.1]))
        points[2] = cmc + thumb[0] * toward
        points[3:5] = _two_link(points[2], target, thumb[1], thumb[2], np.array([1.0, 0.2, -0.3]))
    else:
        if extended[0]:
            radial, palmar = rng.uniform(15, 75), rng.uniform(-10, 40)  # out from the index, some towards the palm
            flex = np.array([rng.uniform(-10, 20), rng.uniform(-15, 25)])
        else:
            radial, palmar = rng.uniform(0, 35), rng.uniform(20, 70)  # across the palm or along the fingers
            flex = np.array([rng.uniform(25, 65), rng.uniform(30, 85)])
        y = np.array([0.0, 1.0, 0.0])
        u = _rotation(np.array([0, 0, 1.0]), -np.radians(radial)) @ y  # towards +x (the thumb side)
        u = _unit(np.cos(np.radians(palmar)) * u + np.sin(np.radians(palmar)) * np.array([0, 0, 1.0]))
        points[2] = cmc + thumb[0] * u
        bend = _unit(np.array([-1.0, 0.0, 0.7]) - float(np.array([-1.0, 0.0, 0.7]) @ u) * u)  # across the palm
        points[3:5] = _chain(points[2], u, bend, thumb[1:], flex)
    return points * size


def _view_rotation(rng: np.random.Generator) -> FloatArray:
    """Hand frame to camera frame: palm (or back, 30%) towards the camera, tilted, any roll."""
    # Base: fingers up in the image (camera -y), palm normal towards the camera (camera -z).
    base = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    if rng.random() < 0.3:
        base = base @ _rotation(np.array([0, 1.0, 0]), np.pi)  # back of the hand to the camera
    tilt = _rotation(np.array([1.0, 0, 0]), np.radians(rng.uniform(-88, 88)))
    turn = _rotation(np.array([0, 1.0, 0]), np.radians(rng.uniform(-88, 88)))
    roll = _rotation(np.array([0, 0, 1.0]), rng.uniform(-np.pi, np.pi))
    rotation: FloatArray = roll @ base @ turn @ tilt
    return rotation


def project(points_m: FloatArray, rotation: FloatArray, distance_m: float, focal_px: float) -> FloatArray:
    """Pinhole projection (x right, y down) of hand points placed ``distance_m`` in front of the camera."""
    camera = points_m @ rotation.T + np.array([0.0, 0.0, distance_m])
    projected: FloatArray = focal_px * camera[:, :2] / camera[:, 2:3]
    return projected


def synthesize(count: int, seed: int = 0, ok_fraction: float = 0.12) -> SyntheticSet:
    """``count`` random projected hands with their finger labels (reproducible from ``seed``)."""
    rng = np.random.default_rng(seed)
    points = np.zeros((count, 21, 2))
    labels = np.zeros((count, 5), dtype=bool)
    oks = np.zeros(count, dtype=bool)
    for i in range(count):
        ok_sign = bool(rng.random() < ok_fraction)
        extended = tuple(bool(b) for b in rng.random(5) < 0.5)
        if ok_sign:
            extended = (False, False, *(bool(b) for b in rng.random(3) < 0.85))
        hand = synthetic_hand_m(rng, extended, ok_sign)
        if rng.random() < 0.5:
            hand[:, 0] = -hand[:, 0]  # a left hand
        hand -= hand[[0, 5, 9, 13, 17]].mean(axis=0)
        px = project(hand, _view_rotation(rng), rng.uniform(0.2, 1.2), 600.0)
        palm_px = float(np.linalg.norm(px[5] - px[17])) + float(np.linalg.norm(px[9] - px[0]))
        points[i] = px + rng.normal(0, 0.015 * palm_px / 2, px.shape)
        labels[i] = extended
        oks[i] = ok_sign
    return SyntheticSet(points, labels, oks)
