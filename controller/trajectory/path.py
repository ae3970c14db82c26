"""Recording the drawn path: one palm pose per detect-pose frame, checked and cleaned when the capture ends.

``PathRecorder.finish`` first drops the drawing's ends where the hand is not yet (or no longer) its open
hand (fingers still straightening, which PnP of the open hand reads centimetres too deep), then solves every
PnP sample again against the open hand learned over the whole drawing (palm_shape.py): each frame was read
against the hand known when it came, which for a first drawing is little more than the model hand (0.4 s of
breathing world landmarks), and a hand of the wrong shape reads depth wrongly as the palm turns; the
drawing's own open-palm frames teach the user's hand far better, and one hand for every sample keeps the
path from bending. Then it bridges short gaps (samples keep their own times; the smoother spans the gap),
cuts the path at a gap longer than ``max_gap_s`` and keeps its longest piece (refused when that leaves under
``MIN_KEPT_SHARE`` of the drawing: a fragment of it would be flown), drops gross outliers (a sample
far from the running median of its neighbours), and refuses with a clear message a path that is too short,
too brief or too sparse to fly.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from controller.errors import UsageError
from controller.messages import FloatArray, HandObservation, HandPose, Trajectory, frozen_array
from controller.profile import TrajectoryProfile
from controller.trajectory.handpose import solve_palm_pose
from controller.trajectory.palm_shape import OpenHandEstimator, not_yet_open_ends
from controller.trajectory.smoothing import noise_sigma

MIN_KEPT_SHARE = 0.8  # a path cut at a gap must keep this share of the drawing's time, or it is refused
OUTLIER_NEIGHBOURS = 3  # samples either side a sample is predicted from (a quadratic in time)
OUTLIER_SIGMA = 6.0  # a prediction error beyond this many noise sigmas (of its axis) is an outlier ...
OUTLIER_STEPS = (
    2.0  # ... and beyond this many of its axis's large steps (90th percentile): a sharp corner is no outlier
)
OUTLIER_ROUNDS = 10
MIN_RATE_HZ = 5.0  # fewer samples per second than this is too sparse to follow the hand
BoolArray = NDArray[np.bool_]


def neighbour_prediction(t_s: FloatArray, position_m: FloatArray) -> FloatArray:
    """Each sample predicted from its OUTLIER_NEIGHBOURS neighbours either side (itself left out) by a
    least-squares quadratic in time; at the ends the window slides inward."""
    count = len(t_s)
    half = OUTLIER_NEIGHBOURS
    width = 2 * half + 1
    centre = np.clip(np.arange(count) - half, 0, count - width)[:, None] + np.arange(width)[None, :]
    own = np.arange(count)[:, None]
    others = np.where(centre == own, -1, centre)
    offsets = np.sort(others, axis=1)[:, 1:]  # drop the one slot that held the sample itself
    dt = t_s[offsets] - t_s[:, None]
    design = np.stack([np.ones_like(dt), dt, dt * dt], axis=-1)  # (N, 2*half, 3)
    normal = np.transpose(design, (0, 2, 1)) @ design
    rhs = np.transpose(design, (0, 2, 1)) @ position_m[offsets]
    coefficients = np.linalg.solve(normal + 1e-12 * np.eye(3), rhs)
    return np.asarray(coefficients[:, 0, :], dtype=np.float64)  # the fit's value at the sample's own time


def outlier_mask(t_s: FloatArray, position_m: FloatArray) -> BoolArray:
    """True for gross outliers: samples far from what their neighbours predict, in noise sigmas of their
    axis and in that axis's large steps (a clean sharp corner is mispredicted by about one step).

    Each round drops the worst sample of every cluster of exceedances (a local maximum among its
    neighbours) and predicts again without it, so one wild sample does not take its neighbours with it.
    """
    count = len(t_s)
    mask = np.zeros(count, dtype=bool)
    window = 2 * OUTLIER_NEIGHBOURS + 1
    if count < 3 * window:
        return mask
    extent = max(float(np.ptp(position_m, axis=0).max()), 1e-9)
    step = np.percentile(np.abs(np.diff(position_m, axis=0)), 90, axis=0)
    tolerance = np.maximum(np.maximum(OUTLIER_SIGMA * noise_sigma(position_m), OUTLIER_STEPS * step), 1e-3 * extent)
    for _ in range(OUTLIER_ROUNDS):
        kept = np.flatnonzero(~mask)
        if len(kept) < 3 * window:
            break
        points = position_m[kept]
        score = np.max(np.abs(points - neighbour_prediction(t_s[kept], points)) / tolerance, axis=1)
        padded = np.pad(score, OUTLIER_NEIGHBOURS, mode="constant")
        local_max = score >= np.max(np.lib.stride_tricks.sliding_window_view(padded, window), axis=1)
        worst = (score > 1.0) & local_max
        if not worst.any():
            break
        mask[kept[worst]] = True
    return mask


class PathRecorder:
    """Collects palm poses while the detect pose is held; ``finish`` turns them into a raw Trajectory."""

    def __init__(self) -> None:
        self._t_s: list[float] = []
        self._poses: list[HandPose] = []
        self._hands: list[HandObservation | None] = []
        self.notes: list[str] = []

    def __len__(self) -> int:
        return len(self._t_s)

    def add(self, t_s: float, pose: HandPose, hand: HandObservation | None = None) -> None:
        """One detect-pose frame's palm pose (and the hand it was solved from, whose world landmarks
        teach the drawing's open hand); a time not after the last one is ignored."""
        if self._t_s and t_s <= self._t_s[-1]:
            return
        if not np.isfinite(pose.position_m).all():
            return
        self._t_s.append(float(t_s))
        self._poses.append(pose)
        self._hands.append(hand)

    def clear(self) -> None:
        self._t_s.clear()
        self._poses.clear()
        self._hands.clear()
        self.notes.clear()

    def finish(self, profile: TrajectoryProfile) -> Trajectory:
        """The raw path (camera frame), cleaned; UsageError saying why when it cannot make a path."""
        self.notes.clear()
        if len(self._t_s) < 2:
            raise UsageError(
                f"no path: the open palm was seen in {len(self._t_s)} frame(s)",
                "hold the open palm toward the camera while you draw, then show OK",
            )
        t_s, poses = self._solved_again(self._opened(), profile.hand_size_scale)
        position = np.vstack([np.asarray(pose.position_m, dtype=np.float64) for pose in poses])
        normal = np.vstack([np.asarray(pose.normal, dtype=np.float64) for pose in poses])
        keep = self._longest_piece(t_s, profile.max_gap_s)
        t_s, position, normal = t_s[keep], position[keep], normal[keep]
        outliers = outlier_mask(t_s, position)
        if outliers.any():
            self.notes.append(f"dropped {int(outliers.sum())} outlier sample(s)")
            t_s, position, normal = t_s[~outliers], position[~outliers], normal[~outliers]
        self._check(t_s, position, profile)
        return Trajectory(
            t_s=frozen_array(t_s, (-1,)),
            position_m=frozen_array(position, (-1, 3)),
            frame="camera",
            normal=frozen_array(normal, (-1, 3)),
        )

    def _opened(self) -> slice:
        """The samples from the first to the last whose hand is the drawing's open hand: the ends of a
        hand still opening (or already closing) go (palm_shape.not_yet_open_ends; a note says how many)."""
        first, last = not_yet_open_ends(self._hands)
        if first or last:
            self.notes.append(
                f"dropped {first} first and {last} last sample(s): the fingers not yet (or no longer) straight"
            )
        return slice(first, len(self._t_s) - last)

    def _solved_again(self, span: slice, hand_size_scale: float) -> tuple[FloatArray, list[HandPose]]:
        """The ``span``'s samples, each solved again against the open hand learned from all their frames,
        when each keeps its rays and its hand and some frame had world landmarks; else as recorded.
        A sample no plausible pose fits against that hand is dropped (a note says how many)."""
        t_s, poses = np.asarray(self._t_s[span]), self._poses[span]
        hands = [hand for hand in self._hands[span] if hand is not None]
        if len(hands) < len(poses) or any(pose.rays is None for pose in poses):
            return t_s, poses
        drawn = OpenHandEstimator()
        if drawn.learn(hands) == 0:
            return t_s, poses
        solved = [
            solve_palm_pose(np.asarray(pose.rays), drawn.object_for(hand), pose.t_s, hand_size_scale)
            for pose, hand in zip(poses, hands, strict=True)
        ]
        kept = [number for number, pose in enumerate(solved) if pose is not None]
        if len(kept) < len(solved):
            self.notes.append(f"{len(solved) - len(kept)} sample(s) fit no pose against the drawing's hand: dropped")
        if len(kept) < 2:
            raise UsageError(
                "no path: the drawing's frames fit no pose against the hand they show",
                "hold the open palm toward the camera, fingers straight, while you draw",
            )
        return t_s[kept], [pose for pose in solved if pose is not None]

    def _longest_piece(self, t_s: FloatArray, max_gap_s: float) -> slice:
        """The longest piece between gaps over ``max_gap_s`` (a note says so); UsageError when it keeps less than
        ``MIN_KEPT_SHARE`` of the drawing's time: the flight would fly a fragment of what was drawn."""
        breaks = np.flatnonzero(np.diff(t_s) > max_gap_s) + 1
        if len(breaks) == 0:
            return slice(0, len(t_s))
        edges = [0, *breaks.tolist(), len(t_s)]
        pieces = [(t_s[b - 1] - t_s[a], a, b) for a, b in itertools.pairwise(edges)]
        kept_s, start, stop = max(pieces)
        drawn_s = float(t_s[-1] - t_s[0])
        gaps_s = t_s[breaks] - t_s[breaks - 1]
        longest = int(np.argmax(gaps_s))
        lost = f"{gaps_s[longest]:.1f} s at {t_s[breaks[longest] - 1] - t_s[0]:.1f} s into the drawing"
        piece = f"{t_s[start] - t_s[0]:.2f}-{t_s[stop - 1] - t_s[0]:.2f} s of the drawing's {drawn_s:.2f} s"
        if kept_s < MIN_KEPT_SHARE * drawn_s:
            raise UsageError(
                f"the hand was lost for {lost} ({len(breaks)} gap(s) over trajectory.max_gap_s {max_gap_s:g} s):"
                f" the longest piece left, {piece}, is {100 * kept_s / max(drawn_s, 1e-9):.0f} % of the drawing"
                f" (at least {100 * MIN_KEPT_SHARE:.0f} % must be kept to fly it)",
                "draw it again with the open palm in view all the way (light it evenly, keep it in the image)",
            )
        self.notes.append(
            f"the hand was lost for {lost} ({len(breaks)} gap(s) over {max_gap_s:g} s); kept the longest piece, {piece}"
        )
        return slice(start, stop)

    @staticmethod
    def _check(t_s: FloatArray, position: FloatArray, profile: TrajectoryProfile) -> None:
        hint = "hold the open palm toward the camera and draw a larger, slower path, then show OK"
        if len(t_s) < profile.min_points:
            raise UsageError(f"path too short: {len(t_s)} samples (at least {profile.min_points} needed)", hint)
        duration = float(t_s[-1] - t_s[0])
        if duration < profile.min_duration_s:
            raise UsageError(
                f"path too short: {duration:.2f} s drawn (at least {profile.min_duration_s:g} s needed)", hint
            )
        rate = (len(t_s) - 1) / duration
        if rate < MIN_RATE_HZ:
            raise UsageError(
                f"path too sparse: {rate:.1f} samples per second (at least {MIN_RATE_HZ:g} needed)",
                "the hand was lost in most frames: light the hand evenly and keep it fully in the image",
            )
        extent = float(np.linalg.norm(np.ptp(position, axis=0)))
        if extent < profile.min_length_m:
            raise UsageError(
                f"path too small: the palm moved {100 * extent:.1f} cm across (at least {100 * profile.min_length_m:g} cm needed)",
                hint,
            )
