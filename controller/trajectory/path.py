"""Recording the drawn path: one palm pose per detect-pose frame, checked and cleaned when the capture ends.

``PathRecorder.finish`` bridges short gaps (samples keep their own times; the smoother spans the
gap), cuts the path at a gap longer than ``max_gap_s`` and keeps its longest piece, drops gross
outliers (a sample far from the running median of its neighbours), and refuses with a clear message
a path that is too short, too brief or too sparse to fly.
"""

from __future__ import annotations

import numpy as np

from controller.errors import UsageError
from controller.messages import FloatArray, HandPose, Trajectory, frozen_array
from controller.profile import TrajectoryProfile

OUTLIER_WINDOW = 5  # samples either side for the running median
OUTLIER_SIGMA = 5.0  # a residual beyond this many robust sigmas is an outlier
MIN_RATE_HZ = 5.0  # fewer samples per second than this is too sparse to follow the hand


def running_median(values: FloatArray, half_window: int) -> FloatArray:
    """Per-column median over ``half_window`` samples either side (the window shrinks at the ends)."""
    count = len(values)
    padded = np.pad(values, ((half_window, half_window), (0, 0)), mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * half_window + 1, axis=0)
    return np.asarray(np.median(windows[:count], axis=-1), dtype=np.float64)


def outlier_mask(position_m: FloatArray) -> FloatArray:
    """True where a sample sits more than OUTLIER_SIGMA robust sigmas from its neighbours' median, on any axis."""
    if len(position_m) < 2 * OUTLIER_WINDOW + 1:
        return np.zeros(len(position_m), dtype=bool)
    residual = position_m - running_median(position_m, OUTLIER_WINDOW)
    sigma = 1.4826 * np.median(np.abs(residual - np.median(residual, axis=0)), axis=0)
    sigma = np.maximum(sigma, 1e-4 * max(float(np.ptp(position_m, axis=0).max()), 1e-6))
    return np.asarray(np.any(np.abs(residual) > OUTLIER_SIGMA * sigma, axis=1))


class PathRecorder:
    """Collects palm poses while the detect pose is held; ``finish`` turns them into a raw Trajectory."""

    def __init__(self) -> None:
        self._t_s: list[float] = []
        self._position_m: list[FloatArray] = []
        self._normal: list[FloatArray] = []
        self.notes: list[str] = []

    def __len__(self) -> int:
        return len(self._t_s)

    def add(self, t_s: float, pose: HandPose) -> None:
        """One detect-pose frame's palm pose; a time not after the last one is ignored."""
        if self._t_s and t_s <= self._t_s[-1]:
            return
        if not np.all(np.isfinite(pose.position_m)):
            return
        self._t_s.append(float(t_s))
        self._position_m.append(np.asarray(pose.position_m, dtype=np.float64))
        self._normal.append(np.asarray(pose.normal, dtype=np.float64))

    def clear(self) -> None:
        self._t_s.clear()
        self._position_m.clear()
        self._normal.clear()
        self.notes.clear()

    def finish(self, profile: TrajectoryProfile) -> Trajectory:
        """The raw path (camera frame), cleaned; UsageError saying why when it cannot make a path."""
        self.notes.clear()
        if len(self._t_s) < 2:
            raise UsageError(
                f"no path: the open palm was seen in {len(self._t_s)} frame(s)",
                "hold the open palm toward the camera while you draw, then show OK",
            )
        t_s = np.asarray(self._t_s)
        position = np.vstack(self._position_m)
        normal = np.vstack(self._normal)
        keep = self._longest_piece(t_s, profile.max_gap_s)
        t_s, position, normal = t_s[keep], position[keep], normal[keep]
        outliers = outlier_mask(position)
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

    def _longest_piece(self, t_s: FloatArray, max_gap_s: float) -> slice:
        breaks = np.flatnonzero(np.diff(t_s) > max_gap_s) + 1
        if len(breaks) == 0:
            return slice(0, len(t_s))
        edges = [0, *breaks.tolist(), len(t_s)]
        pieces = [(t_s[b - 1] - t_s[a], a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]
        _, start, stop = max(pieces)
        self.notes.append(
            f"the hand was lost for more than {max_gap_s:g} s {len(breaks)} time(s); kept the longest piece, "
            f"{t_s[start]:.2f}-{t_s[stop - 1]:.2f} s"
        )
        return slice(start, stop)

    @staticmethod
    def _check(t_s: FloatArray, position: FloatArray, profile: TrajectoryProfile) -> None:
        hint = "hold the open palm toward the camera and draw a larger, slower path, then show OK"
        if len(t_s) < profile.min_points:
            raise UsageError(f"path too short: {len(t_s)} samples (at least {profile.min_points} needed)", hint)
        duration = float(t_s[-1] - t_s[0])
        if duration < profile.min_duration_s:
            raise UsageError(f"path too short: {duration:.2f} s drawn (at least {profile.min_duration_s:g} s needed)", hint)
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
