"""Hand geometry that does not depend on who, which hand, how far or how rotated.

Everything here works on a ``(21, D)`` array of landmark positions (D = 2 for image pixels, 3 for
metric world landmarks) and only uses ratios of lengths and angles between bones, so it is the same
for a left or right hand, any rotation in the image plane, any distance and any hand size.

The two principles behind the finger reading:
- a straight finger is a straight chain of bones, and a straight chain stays straight in any
  projection; a curled finger's chain folds (its end-to-end length is much shorter than its bones);
- an extended finger continues the palm outward, a curled one turns back towards the wrist.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.messages import FingerStates, FloatArray, HandObservation

WRIST = 0
THUMB = (1, 2, 3, 4)  # CMC, MCP, IP, TIP
INDEX = (5, 6, 7, 8)  # MCP, PIP, DIP, TIP
MIDDLE = (9, 10, 11, 12)
RING = (13, 14, 15, 16)
PINKY = (17, 18, 19, 20)
FOUR = (INDEX, MIDDLE, RING, PINKY)  # the four fingers (not the thumb)
FINGERS = {"thumb": THUMB, "index": INDEX, "middle": MIDDLE, "ring": RING, "pinky": PINKY}
PALM = (WRIST, 5, 9, 13, 17)  # wrist and the four finger MCP joints: the palm centre is their mean

BONES: tuple[tuple[int, int], ...] = (
    (0, 1), (1, 2), (2, 3), (3, 4),
    (0, 5), (5, 6), (6, 7), (7, 8),
    (5, 9), (9, 10), (10, 11), (11, 12),
    (9, 13), (13, 14), (14, 15), (15, 16),
    (13, 17), (0, 17), (17, 18), (18, 19), (19, 20),
)  # fmt: skip

_EPS = 1e-9

# Finger reading thresholds (dimensionless ratios and cosines), from hand anatomy rather than data:
# a finger whose PIP and DIP joints each bend ~30 degrees keeps ~93% of its length end to end
# (straightness 0.93); a curled finger (PIP ~90, DIP ~60 degrees) keeps ~45%. The midpoint 0.78 separates
# them. An extended finger continues the palm axis (cosine near 1); the knuckle alone can bend a
# straight finger ~100 degrees (pointing down from a level hand), a curled finger turns back further,
# so the outward cue only vetoes fingers turned back by more than ~110 degrees (cosine -0.3).
STRAIGHT_MID = 0.78
STRAIGHT_WIDTH = 0.05
OUTWARD_MID = -0.3
OUTWARD_WIDTH = 0.12
# A straight line keeps the ratios of its parts in any (affine) projection, so an extended finger
# shows its anatomical proportions: middle + distal phalanx about 1.1 times the proximal one
# (log ratio 0.1). A curled finger seen so that it looks straight has its parts foreshortened
# unevenly. Allowed: log ratio within PROPORTION_TOLERANCE (a factor of ~2) of the anatomical value.
PROPORTION_LOG = 0.1
PROPORTION_TOLERANCE = 0.75
PROPORTION_WIDTH = 0.1
# The tolerance is one-sided: a curled finger can only look straight when its curl plane is seen edge
# on from the side where the middle phalanx is the longest part; its outer parts then look too long
# (log ratio above ~0), never too short. Outer parts much shorter than the proximal phalanx (a finger
# pointing at the camera, or a landmark placed short) are allowed down to a factor ~3.3 (-1.2).
PROPORTION_LOWEST_LOG = -1.2
# The thumb is extended when its tip stands free of the other fingers: tucked across the palm or the
# fingers, or touching them, its tip lies within ~0.2 palm widths (index MCP to pinky MCP) of some
# landmark of the other four fingers; held out it is ~0.5-1 palm widths from the nearest.
THUMB_FREE_MID = 0.38
THUMB_FREE_WIDTH = 0.07
# ... and a thumb folded across the palm has its tip inside the palm (the polygon of the wrist and
# the four knuckles), where no other landmark lies to measure the clearance against.
PALM_OUTSIDE_WIDTH = 0.05  # palm widths
# ... and an extended thumb reaches away from the wrist: its tip lies ~2 palm sizes from it (CMC ->
# tip is ~1.6 palm widths, the CMC ~0.5 from the wrist); a thumb folded down under the fingers keeps
# its tip near the wrist. Below 0.9 palm sizes it is not out, whatever its clearance.
THUMB_REACH_MID = 0.9  # palm sizes
THUMB_REACH_WIDTH = 0.1
# A thumbs-up (or down) needs the thumb to stand out of the fist (thumb_standout) by at least half
# of its two free phalanges (~0.9 palm widths), not merely lie free along the side of the fist.
THUMB_STANDOUT_MID = 0.45  # palm widths
THUMB_STANDOUT_WIDTH = 0.08
# ... or stand well clear of the fist: a thumb lying along the fist or wrapped over its front keeps its
# tip within ~0.7 palm widths of some finger landmark (it rests on them); a thumb whose tip is more
# than 0.8 away is held out, even when foreshortened so much that it hardly stands beyond the fist.
THUMB_CLEAR_MID = 0.8  # palm widths
THUMB_CLEAR_WIDTH = 0.06
# The model hand's palm length (wrist to middle knuckle) over its width (index to little knuckle).
# A tilted palm is foreshortened along one direction only, so the larger of its width and its
# length / 1.43 is a hand-size unit that survives any view but edge-on.
PALM_LENGTH_PER_WIDTH = 1.43
# A fist's curled fingers are packed against the palm: their tips fold back past the knuckles towards
# the wrist (the model fist: 0.4 palm sizes back along the wrist -> knuckle axis, on average over the
# four). A relaxed or half-closed hand (joints bent about half way) still ends beyond its knuckles
# (the model relaxed hand: +0.4; extended +1.35), seen in the plane of the palm and from the front
# alike. The boundary sits at +0.15 rather than midway (0): a loose real fist's index reaches further.
PACKED_REACH_MID = 0.15  # palm sizes beyond the knuckles, mean of index..pinky
PACKED_REACH_WIDTH = 0.05
# The reach is read along the wrist -> knuckle axis, which a palm seen from the knuckles (or the
# wrist) foreshortens until it says nothing: the cue fades out as the palm's apparent length falls
# from 0.6 to 0.3 of its size (a fist seen from the knuckle side is then read by its curled fingers).
PACKED_TRUST_FULL = 0.6
PACKED_TRUST_NONE = 0.3
# A thumb across the palm: in the hand's own axes (``hand_frame``) its tip lies beyond the middle
# finger's knuckle line, towards the little finger. An extended thumb, abducted or lying along the
# index, keeps its tip on the index's side (MediaPipe's world landmarks of the shared photos: the
# five-hands' and thumbs-ups' tips 0.4-1.1 palm widths beyond the index knuckle, 10th-90th percentile;
# the V signs' 0.5-0.85 on the little finger's side of it, the middle knuckle ~0.33 in). The soft edge:
# a quarter of the knuckle spacing.
THUMB_CROSSED_WIDTH = 0.08  # palm widths
# The thumb's pad: the outer part of its last phalanx (IP joint -> tip), this fraction of it from the
# tip; the part that meets the index in an OK's ring, wherever along it the tip landmark is drawn.
THUMB_PAD_FRACTION = 0.5
# A thumb held out of the palm, seen in the hand's own axes, has its tip beyond the index knuckle on the
# thumb's side by more than a finger's width (a quarter of the palm's width; the shared five-hands' tips
# 0.44-1.07 palm widths beyond it, 10th-90th percentile); a thumb folded across the palm or over curled
# fingers keeps its tip on the palm's side of it (the shared 0- to 4-hands' at most 0.0, 90th percentile).
THUMB_OUT_MID = 0.25  # palm widths beyond the index knuckle
# The 3-D reading of a finger is used only where it agrees with the image: the finger's landmarks, the
# 3-D ones seen from the camera, within a finger's width of the image's (``world_image_gap``).
WORLD_GAP_MID = 0.3  # palm sizes
WORLD_GAP_WIDTH = 0.05
# A finger whose image is foreshortened (its bones drawn under 0.6 of their 3-D length at the hand's image
# scale) points along the line of sight: the image cannot tell a straight finger from a folded one (a ring
# finger raised part bent between curled neighbours, its outer phalanges towards the camera, reads folded:
# the finger_counts bench's missed fingers 0.40-0.58, 5th-75th percentile; those read right: median 1.0).
FORESHORTENED_MID = 0.6
FORESHORTENED_WIDTH = 0.05
# ... and the 3-D reading raises it only when the finger reaches beyond a relaxed one's (its tip +0.4 palm
# sizes beyond its knuckle, ``fingertip_reaches``): the bench's raised part-bent fingers reach 0.43-0.85
# (5th-95th percentile), where MediaPipe's 3-D draws a real fist's index (seen end on, a shared video) straight
# but reaching only 0.16-0.23, and a webcam three's curled index 0.39.
RAISED_REACH_MID = 0.4  # palm sizes
RAISED_REACH_WIDTH = 0.05
# ... and not when the thumb's tip holds the finger's tip down (within 0.3 palm sizes in 3-D: the shared webcam
# three-hands whose thumb holds the little finger, 0.20-0.22; MediaPipe's 3-D draws that finger straight; the
# raised fingers it read right 0.47 or more from the thumb).
THUMB_HOLD_MID = 0.3  # palm sizes
THUMB_HOLD_WIDTH = 0.05


# Plain-float arithmetic (math, not numpy, for these scalars) keeps a hand's reading well under the
# tick budget: numpy's per-call overhead dominates on 21 points.
def sigmoid(x: float) -> float:
    """The logistic step used for every soft threshold."""
    return 1.0 / (1.0 + math.exp(-min(max(float(x), -40.0), 40.0)))


def _norm(v: FloatArray) -> float:
    return math.sqrt(float(v @ v))


def cosine(a: FloatArray, b: FloatArray) -> float:
    """The cosine of the angle between ``a`` and ``b``; 0 when either has no length."""
    na, nb = _norm(a), _norm(b)
    if na < _EPS or nb < _EPS:
        return 0.0
    return float(a @ b) / (na * nb)


def image_points_px(hand: HandObservation, width_px: int, height_px: int) -> FloatArray:
    """The 21 image landmarks in pixels (x right, y down), so that angles are true to the image."""
    return np.column_stack((hand.image[:, 0] * width_px, hand.image[:, 1] * height_px))


def palm_center_norm(hand: HandObservation) -> tuple[float, float]:
    """The palm centre (mean of wrist and finger MCPs) in normalised image coordinates."""
    centre = hand.image[list(PALM), :2].mean(axis=0)
    return float(centre[0]), float(centre[1])


def straightness(points: FloatArray, chain: tuple[int, ...]) -> float:
    """End-to-end length of a chain of joints over the sum of its bone lengths: 1 straight, ~0.4 curled."""
    path = points[list(chain)]
    bones = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    if bones < _EPS:
        return 0.0
    return _norm(path[-1] - path[0]) / bones


@dataclass(frozen=True, slots=True)
class FingerReading:
    """How extended each finger is, as a probability in [0, 1], thumb to pinky."""

    thumb: float
    index: float
    middle: float
    ring: float
    pinky: float

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        return (self.thumb, self.index, self.middle, self.ring, self.pinky)

    def states(self) -> FingerStates:
        return FingerStates(*(p >= 0.5 for p in self.as_tuple()))


def finger_extension(points: FloatArray, chain: tuple[int, int, int, int], projected: bool = True) -> float:
    """Probability that one of index..pinky is extended: straight, continuing the palm outward, in proportion.

    ``projected=False``: the points are a hand's metric 3-D landmarks, where no view makes a curled
    finger look straight, so the proportion cue (a projection's) is not asked; MediaPipe's world
    landmarks also draw the phalanges in other proportions than a hand's (outer over proximal, log
    ratio 0.4-0.8 on the shared OK signs' raised fingers, against ~0.2 in the image).
    """
    mcp, _, _, tip = chain
    straight = straightness(points, chain)
    outward = cosine(points[tip] - points[mcp], points[mcp] - points[WRIST])
    if not projected:
        return sigmoid((straight - STRAIGHT_MID) / STRAIGHT_WIDTH) * sigmoid((outward - OUTWARD_MID) / OUTWARD_WIDTH)
    proximal = _norm(points[chain[1]] - points[mcp])
    distal = _norm(points[chain[2]] - points[chain[1]]) + _norm(points[tip] - points[chain[2]])
    log_ratio = float(np.log(max(distal, _EPS) / max(proximal, _EPS)))
    p_straight = sigmoid((straight - STRAIGHT_MID) / STRAIGHT_WIDTH)
    p_outward = sigmoid((outward - OUTWARD_MID) / OUTWARD_WIDTH)
    p_proportion = sigmoid((PROPORTION_LOG + PROPORTION_TOLERANCE - log_ratio) / PROPORTION_WIDTH) * sigmoid(
        (log_ratio - PROPORTION_LOWEST_LOG) / PROPORTION_WIDTH
    )
    return p_straight * p_outward * p_proportion


def palm_width(points: FloatArray) -> float:
    """Index MCP to pinky MCP: a hand-size unit that does not change when fingers bend."""
    return _norm(points[INDEX[0]] - points[PINKY[0]])


def palm_size(points: FloatArray) -> float:
    """The palm's size: its width, or its length in widths when the width is foreshortened."""
    width = palm_width(points)
    length = _norm(points[MIDDLE[0]] - points[WRIST])
    return max(width, length / PALM_LENGTH_PER_WIDTH)


def fingertip_reaches(points: FloatArray) -> tuple[float, float, float, float]:
    """How far each of index..pinky's tips reaches beyond its knuckle along the wrist -> knuckle axis, in palm sizes.

    About +1.35 for an extended finger, +0.4 for a relaxed one, -0.4 for a fist's, whose tip folds back.
    """
    size = palm_size(points)
    index, middle, ring, pinky = (_fingertip_reach(points, chain, size) for chain in FOUR)
    if math.inf in (index, middle, ring, pinky):
        return (math.inf, math.inf, math.inf, math.inf)
    return (index, middle, ring, pinky)


def _fingertip_reach(points: FloatArray, chain: tuple[int, ...], size: float) -> float:
    """How far one finger's tip reaches beyond its knuckle along the wrist -> knuckle axis, in units of ``size``; inf if collapsed."""
    knuckle = points[chain[0]]
    axis = knuckle - points[WRIST]
    length = _norm(axis)
    if size < _EPS or length < _EPS:
        return math.inf
    return float((points[chain[3]] - knuckle) @ axis) / (length * size)


@dataclass(frozen=True, slots=True)
class Packing:
    """How packed against the palm a hand's fingers are: their tip reaches and how far the view lets us tell.

    Read from the metric 3-D world landmarks when the hand has them: there the reach is the hand's own,
    whatever the view (real fists: -0.6 to -0.2; a relaxed hand tilted towards the camera can look
    packed in the image). From the 2-D points otherwise, where the cue fades as the palm is
    foreshortened along its length (``PACKED_TRUST_*``) and says nothing.
    """

    reaches: tuple[float, float, float, float]  # index..pinky, palm sizes
    trust: float  # 1: the reaches are to be believed; 0: the view cannot tell packed from half bent

    @staticmethod
    def of(points: FloatArray, world_m: FloatArray | None = None) -> Packing:
        if world_m is not None:
            return Packing(fingertip_reaches(np.asarray(world_m)), 1.0)
        size = palm_size(points)
        if size < _EPS:
            return Packing((math.inf, math.inf, math.inf, math.inf), 1.0)
        apparent_length = _norm(points[MIDDLE[0]] - points[WRIST]) / (PALM_LENGTH_PER_WIDTH * size)
        trust = (apparent_length - PACKED_TRUST_NONE) / (PACKED_TRUST_FULL - PACKED_TRUST_NONE)
        return Packing(fingertip_reaches(points), min(max(trust, 0.0), 1.0))

    def probability(self, fingers: tuple[int, ...] = (0, 1, 2, 3)) -> float:
        """Probability that the given fingers (0 index .. 3 pinky) are packed as a fist's are, not merely bent."""
        if not fingers:
            return 1.0
        reach = sum(self.reaches[f] for f in fingers) / len(fingers)
        packed = sigmoid((PACKED_REACH_MID - reach) / PACKED_REACH_WIDTH)
        return 1.0 - self.trust * (1.0 - packed)


def fist_packing(points: FloatArray, world_m: FloatArray | None = None) -> float:
    """Probability that all four fingers are packed against the palm as a fist's are (``Packing``)."""
    return Packing.of(points, world_m).probability()


def _thumb_gap(points: FloatArray) -> float:
    """Distance from the thumb tip to the nearest landmark of the four fingers, in the points' units."""
    return float(np.min(np.linalg.norm(points[INDEX[0] :] - points[THUMB[3]], axis=1)))


def thumb_clearance(points: FloatArray) -> float:
    """Distance from the thumb tip to the nearest landmark of the four fingers, in palm widths."""
    width = palm_width(points)
    if width < _EPS:
        return 0.0
    return _thumb_gap(points) / width


def _segment_distance(point: FloatArray, a: FloatArray, b: FloatArray) -> float:
    ab = b - a
    length2 = float(ab @ ab)
    u = 0.0 if length2 < _EPS else min(max(float((point - a) @ ab) / length2, 0.0), 1.0)
    return _norm(point - (a + u * ab))


def _segments_distance(p0: FloatArray, p1: FloatArray, q0: FloatArray, q1: FloatArray) -> float:
    """The shortest distance between segments p0-p1 and q0-q1 (2-D or 3-D; closest points clamped to both)."""
    a0, a1, b0, b1 = p0.tolist(), p1.tolist(), q0.tolist(), q1.tolist()  # plain floats: see ``sigmoid``
    d1 = [y - x for x, y in zip(a0, a1, strict=True)]
    d2 = [y - x for x, y in zip(b0, b1, strict=True)]
    r = [x - y for x, y in zip(a0, b0, strict=True)]
    a, e, f = sum(x * x for x in d1), sum(x * x for x in d2), sum(x * y for x, y in zip(d2, r, strict=True))
    b, c = sum(x * y for x, y in zip(d1, d2, strict=True)), sum(x * y for x, y in zip(d1, r, strict=True))
    if a < _EPS or e < _EPS:  # a segment collapsed to a point
        return _segment_distance(p0, q0, q1) if a < _EPS else _segment_distance(q0, p0, p1)
    denominator = a * e - b * b
    s = min(max((b * f - c * e) / denominator, 0.0), 1.0) if denominator > _EPS else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t, s = 0.0, min(max(-c / a, 0.0), 1.0)
    elif t > 1.0:
        t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    return math.sqrt(sum((x + s * u - y - t * v) ** 2 for x, u, y, v in zip(a0, d1, b0, d2, strict=True)))


def thumb_index_touch(points: FloatArray) -> tuple[float, float]:
    """The thumb tip's distance to the index tip, and the thumb's pad's to the index's outer two phalanges, in palm sizes.

    An OK ring closes where the thumb tip meets the index's end; seen from the side, or drawn by
    MediaPipe with the tip short, the thumb lies against the index's last phalanges instead, and
    with its pad (the outer part of its last phalanx, ``THUMB_PAD_FRACTION``), not only its tip: a
    thumb pressed on the index's nail from in front has its tip landmark beyond the contact.
    """
    size = palm_size(points)
    if size < _EPS:
        return math.inf, math.inf
    tip = points[THUMB[3]]
    pad = tip + THUMB_PAD_FRACTION * (points[THUMB[2]] - tip)
    pip, dip, index_tip = points[INDEX[1]], points[INDEX[2]], points[INDEX[3]]
    to_tip = _norm(tip - index_tip)
    to_phalanges = min(_segments_distance(tip, pad, pip, dip), _segments_distance(tip, pad, dip, index_tip))
    return to_tip / size, to_phalanges / size


def thumb_held_out(points: FloatArray) -> float:
    """Probability that the thumb is held out of the fist (a thumbs-up's), not resting along or over it.

    Held out = it stands out beyond the fist along its own direction (``thumb_standout``) or its tip is
    well clear of every finger (``thumb_clearance``), which a foreshortened thumb still is.
    """
    standing = sigmoid((thumb_standout(points) - THUMB_STANDOUT_MID) / THUMB_STANDOUT_WIDTH)
    clear = sigmoid((thumb_clearance(points) - THUMB_CLEAR_MID) / THUMB_CLEAR_WIDTH)
    return max(standing, clear)


def _thumb_extension(points: FloatArray) -> float:
    """Probability that the thumb is extended: its tip free of the fingers, outside the palm, away from the wrist.

    Measured in palm sizes (``palm_size``), which a hand turned about its length does not shrink as it
    shrinks the palm's width: a tucked thumb then stays tucked.
    """
    size = palm_size(points)
    if size < _EPS:
        return 0.0
    tip = points[THUMB[3]]
    clearance = _thumb_gap(points) / size
    outside = _signed_distance_outside(points[list(PALM)][:, :2], tip[:2]) / size
    reach = _norm(tip - points[WRIST]) / size
    return (
        sigmoid((clearance - THUMB_FREE_MID) / THUMB_FREE_WIDTH)
        * sigmoid(outside / PALM_OUTSIDE_WIDTH)
        * sigmoid((reach - THUMB_REACH_MID) / THUMB_REACH_WIDTH)
    )


def _signed_distance_outside(polygon: FloatArray, point: FloatArray) -> float:
    """Distance from ``point`` to a closed 2-D polygon's boundary, negative inside (even-odd rule)."""
    inside = False
    nearest = math.inf
    px, py = float(point[0]), float(point[1])
    corners = [(float(x), float(y)) for x, y in polygon[:, :2]]
    for (ax, ay), (bx, by) in zip(corners, corners[1:] + corners[:1], strict=True):
        ex, ey = bx - ax, by - ay
        length2 = ex * ex + ey * ey
        u = 0.0 if length2 == 0.0 else min(max(((px - ax) * ex + (py - ay) * ey) / length2, 0.0), 1.0)
        nearest = min(nearest, math.hypot(px - (ax + u * ex), py - (ay + u * ey)))
        if (ay > py) != (by > py):
            crossing_x = ax + (py - ay) * ex / ey
            if px < crossing_x:
                inside = not inside
    return -nearest if inside else nearest


def thumb_standout(points: FloatArray) -> float:
    """How far the thumb tip stands beyond the four fingers along the thumb's own direction, in palm widths.

    Measured from the thumb MCP towards its tip: the tip's reach minus the furthest reach of any
    landmark of the other fingers. A thumbs-up thumb stands out of the fist by about its two free
    phalanges (~0.9 palm widths); a thumb resting on the curled fingers hardly stands out at all.
    """
    width = palm_width(points)
    direction = points[THUMB[3]] - points[THUMB[1]]
    length = _norm(direction)
    if width < _EPS or length < _EPS:
        return 0.0
    reach = (points[INDEX[0] :] - points[THUMB[1]]) @ (direction / length)
    return (length - float(reach.max())) / width


def hand_frame(world_m: FloatArray) -> FloatArray:
    """The 3-D landmarks in the hand's own axes: across the palm, along it (wrist -> middle knuckle), out of it.

    Any view of the hand gives the same coordinates, so cues read from them (the thumb's, in
    ``thumb_3d``) do not change with the hand's rotation, where the image foreshortens them; the
    palm-plane coordinates (the first two) are where the palm polygon of ``_thumb_extension`` lies.
    """
    points = np.asarray(world_m, dtype=np.float64)
    along = points[MIDDLE[0]] - points[WRIST]
    across = points[INDEX[0]] - points[PINKY[0]]
    normal = np.cross(across, along)
    across = np.cross(along, normal)
    framed: FloatArray = points - points[WRIST]
    lengths = np.array([_norm(across), _norm(along), _norm(normal)])
    if lengths.min() < _EPS:  # collapsed landmarks: no axes to turn into
        return framed
    axes = np.stack((across, along, normal)) / lengths[:, None]
    turned: FloatArray = framed @ axes.T
    return turned


def thumb_3d(world_m: FloatArray) -> tuple[float, float]:
    """The thumb's extension and held-out probabilities read from the hand's 3-D landmarks (``hand_frame``)."""
    framed = hand_frame(world_m)
    return _thumb_extension(framed), thumb_held_out(framed)


def thumb_crossed(world_m: FloatArray) -> float:
    """Probability that the thumb's tip lies across the palm, beyond the middle finger's knuckle line (3-D, ``hand_frame``).

    Only a thumb folded across the palm (opposed: a V sign's thumb holding the curled fingers, a
    tucked thumb) reaches there; an extended one keeps its tip on the index's side of the palm,
    however it is held (``THUMB_CROSSED_WIDTH``). Read in the hand's own axes, it does not change with
    the view, where the image spreads a thumb lying in front of the palm away from the fingers.
    """
    return _thumb_crossed(hand_frame(world_m))


def _thumb_crossed(framed: FloatArray) -> float:
    """``thumb_crossed`` of landmarks already in the hand's own axes (``hand_frame``)."""
    width = palm_width(framed)
    if width < _EPS:
        return 0.0
    return sigmoid((float(framed[MIDDLE[0], 0]) - float(framed[THUMB[3], 0])) / (THUMB_CROSSED_WIDTH * width))


def _thumb_out_of_palm(framed: FloatArray) -> float:
    """Probability that the thumb's tip lies out beyond the index knuckle, on the thumb's side of the palm.

    ``framed``: the 3-D landmarks in the hand's own axes (``hand_frame``). The counterpart of
    ``thumb_crossed``: only a thumb held out of the palm reaches there (``THUMB_OUT_MID``, soft edge
    ``THUMB_CROSSED_WIDTH``); a thumb folded across the palm, or lying over the curled fingers, stays on
    the palm's side of the index knuckle, however it is seen.
    """
    width = palm_width(framed)
    if width < _EPS:
        return 0.0
    beyond = (float(framed[THUMB[3], 0]) - float(framed[INDEX[0], 0])) / width
    return sigmoid((beyond - THUMB_OUT_MID) / THUMB_CROSSED_WIDTH)


def world_image_gap(image_px: FloatArray, world_m: FloatArray, chain: tuple[int, ...]) -> float:
    """How far a finger's 3-D landmarks, seen from the camera, lie from where the image draws it, in palm sizes.

    MediaPipe's world landmarks share the camera's axes, so their x, y (scaled and centred onto the
    image landmarks, least squares) should fall on the image's points: on the shared photos a finger's
    worst landmark is 0.11-0.14 palm sizes off (median; 0.24 at the 95th percentile). A finger the two
    readings place a finger's width or more apart is two different guesses, and the 3-D one is not to be used.
    """
    world, image, scale = _world_onto_image(image_px, world_m)
    size = palm_size(image_px)
    if size < _EPS or scale == 0.0:
        return math.inf
    rows = list(chain)
    return float(np.linalg.norm(scale * world[rows] - image[rows], axis=1).max()) / size


def _world_onto_image(image_px: FloatArray, world_m: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """The 3-D landmarks' x, y and the image's, each centred, and the scale (px per m) fitting the first onto the second.

    Least squares over the whole hand; 0 when the landmarks have collapsed.
    """
    world = np.asarray(world_m, dtype=np.float64)[:, :2]
    world = world - world.mean(axis=0)
    image = image_px[:, :2] - image_px[:, :2].mean(axis=0)
    denominator = float((world * world).sum())
    scale = float((world * image).sum()) / denominator if denominator >= _EPS else 0.0
    return world, image, scale


def _bone_length(points: FloatArray, chain: tuple[int, ...]) -> float:
    """The sum of a chain's bone lengths."""
    return float(np.linalg.norm(np.diff(points[list(chain)], axis=0), axis=1).sum())


def judged_finger(
    image_px: FloatArray, world_m: FloatArray, chain: tuple[int, int, int, int], extension: float
) -> float:
    """The image's extension of one of index..pinky, raised to the 3-D reading's where the image sees the finger end on,
    lowered towards it where the 3-D finger reaches no further than a relaxed one (``_lowered_finger``).

    Foreshortened (``FORESHORTENED_MID``: pointing along the line of sight), a straight finger and a
    folded one draw alike, and the image reads a raised finger part bent towards the camera as folded;
    MediaPipe's metric 3-D landmarks keep its straightness and direction (``finger_extension``, not
    projected). It is raised only if it also reaches beyond a relaxed finger (``RAISED_REACH_MID``) and
    the thumb does not hold its tip (``THUMB_HOLD_MID``), where the 3-D finger lies where the image draws
    it (``world_agreement``); a raised finger seen broadside is read by the image alone.
    """
    world = np.asarray(world_m, dtype=np.float64)
    lowered = _lowered_finger(image_px, world, chain, extension)
    if lowered < extension or extension >= 0.5:
        return lowered
    extension_3d = finger_extension(world, chain, projected=False)
    if extension_3d <= extension:
        return extension
    _, _, scale = _world_onto_image(image_px, world)
    length_3d = _bone_length(world, chain) * abs(scale)
    size = palm_size(world)
    if length_3d < _EPS or size < _EPS:
        return extension
    seen_end_on = sigmoid((FORESHORTENED_MID - _bone_length(image_px[:, :2], chain) / length_3d) / FORESHORTENED_WIDTH)
    raised = sigmoid((_fingertip_reach(world, chain, size) - RAISED_REACH_MID) / RAISED_REACH_WIDTH)
    free = sigmoid((_norm(world[chain[3]] - world[THUMB[3]]) / size - THUMB_HOLD_MID) / THUMB_HOLD_WIDTH)
    return max(extension, extension_3d * seen_end_on * raised * free * world_agreement(image_px, world, chain))


def _lowered_finger(
    image_px: FloatArray, world: FloatArray, chain: tuple[int, int, int, int], extension: float
) -> float:
    """The image's extension lowered towards the 3-D reading's where the 3-D finger reaches no further than a relaxed one.

    A bent finger whose fold runs along the line of sight draws half straight, or straight, in the image (a V's
    ring and little finger with the hand's top towards the camera, a pointing hand's middle finger); its 3-D tip
    stays short of a relaxed finger's reach beyond its knuckle (``RAISED_REACH_MID``, 0.4 palm sizes), which no
    extended finger's is (~1.35), where the 3-D finger lies where the image draws it. The fist and every finger a
    pose wants curled still have to be packed (``Packing``): a relaxed finger lowered is no curled one for them.
    """
    size = palm_size(world)
    if size < _EPS:
        return extension
    short = sigmoid((RAISED_REACH_MID - _fingertip_reach(world, chain, size)) / RAISED_REACH_WIDTH)
    if (
        short < 0.01
    ):  # reaching out: left as read, without the 3-D finger's reading (most fingers: the per-frame budget)
        return extension
    extension_3d = finger_extension(world, chain, projected=False)
    if extension_3d >= extension:
        return extension
    weight = short * world_agreement(image_px, world, chain)
    return extension - weight * (extension - extension_3d)


def world_agreement(image_px: FloatArray, world_m: FloatArray, chain: tuple[int, ...]) -> float:
    """Probability that a finger's 3-D landmarks and the image's draw the same finger (``world_image_gap`` within ``WORLD_GAP_MID``)."""
    return sigmoid((WORLD_GAP_MID - world_image_gap(image_px, world_m, chain)) / WORLD_GAP_WIDTH)


def judged_thumb(image_px: FloatArray, world_m: FloatArray, thumb: float) -> float:
    """The image's thumb extension ``thumb`` judged against the palm in 3-D, where the 3-D thumb agrees with the image.

    Folded across the palm (``thumb_crossed``) it is not extended, whatever the image shows. Held out of
    the palm (extended in 3-D, its tip beyond the index knuckle: ``_thumb_out_of_palm``) it is, where the
    image lays a thumb held out towards or away from the camera over the fingers and reads it tucked.
    The 3-D reading only raises the image's thumb there (the extension is read only when it could).
    """
    framed = hand_frame(world_m)
    agreement = world_agreement(image_px, world_m, THUMB)
    out = agreement * _thumb_out_of_palm(framed)
    if out > thumb:
        thumb = max(thumb, out * _thumb_extension(framed))
    return thumb * (1.0 - agreement * _thumb_crossed(framed))


def read_fingers(points: FloatArray) -> FingerReading:
    """Extension probabilities of the five fingers from 21 landmark positions (2-D or 3-D)."""
    return FingerReading(
        thumb=_thumb_extension(points),
        index=finger_extension(points, INDEX),
        middle=finger_extension(points, MIDDLE),
        ring=finger_extension(points, RING),
        pinky=finger_extension(points, PINKY),
    )
