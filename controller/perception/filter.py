"""A constant-velocity Kalman filter over the 21 image landmarks of the followed hand.

Each of the 63 coordinates (x, y and MediaPipe's z, all in pixels of the image width/height) is a
position-velocity pair with the same model, and all are measured together, so they share one 2x2
covariance: the filter is a handful of numpy operations per frame (no per-landmark Python loop).
The maths is filterpy's (``KalmanFilter`` with ``Q_discrete_white_noise(dim=2)``), written out in
numpy: 63 filterpy filters would cost ~1 ms a frame, its 2.0 ``update()`` mis-shapes 1-D
measurements, and even its Q helper costs ~25 us a call (scipy's block_diag) on the per-frame path;
tests/perception/test_filter.py checks this filter against filterpy's, step by step.

Per frame:
- gating: a measurement whose landmarks (their median) land further than ``gate_hand_sizes``
  hand sizes from the prediction is rejected as an outlier (a false or another hand; a real hand,
  even waving, moves far less in one frame) and the track is predicted instead;
  ``gate_reset_frames`` rejections in a row mean the hand really is there now, and the track
  restarts from the measurement. A sigma gate on the constant-velocity prediction was tried first
  and rejected: it flags real waving (3000 px/s) as outliers unless the process noise is so large
  that the filter no longer smooths;
- short misses: for up to ``max_prediction_s`` after the last measurement the predicted hand is
  reported (with its last score and world landmarks);
- timeout: ``drop_after_s`` after the last measurement the track is forgotten; a hand seen later
  starts a fresh track.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.messages import HandFrame, HandObservation, frozen_array
from controller.profile import LandmarkFilterProfile

_INITIAL_SPEED_STD_PX_PER_S = 1000.0  # how fast a newly seen hand might already be moving


@dataclass(slots=True)
class FilterStats:
    """What the filter did, for logs and the benchmark."""

    frames: int = 0
    measurements: int = 0
    gated: int = 0
    predicted: int = 0
    tracks_started: int = 0
    tracks_dropped: int = 0


class LandmarkFilter:
    """Feed it HandFrames in time order; it returns them with the followed hand filtered (hand 0)."""

    def __init__(self, settings: LandmarkFilterProfile) -> None:
        self.settings = settings
        self.stats = FilterStats()
        self._position_px: np.ndarray | None = None  # (21, 3)
        self._velocity_px_per_s: np.ndarray | None = None  # (21, 3)
        self._covariance = np.zeros((2, 2))  # shared by every coordinate: [[pos, pos-vel], [vel-pos, vel]]
        self._t_s = 0.0  # time of the state
        self._last_measured_t_s = 0.0
        self._gated_in_row = 0
        self._scale_px = np.ones(3)
        self._last_hand: HandObservation | None = None

    @property
    def tracking(self) -> bool:
        return self._position_px is not None

    def reset(self) -> None:
        if self._position_px is not None:
            self.stats.tracks_dropped += 1
        self._position_px = None
        self._velocity_px_per_s = None
        self._last_hand = None
        self._gated_in_row = 0

    def __call__(self, frame: HandFrame) -> HandFrame:
        return self.step(frame)

    def step(self, frame: HandFrame) -> HandFrame:
        """The frame with its followed hand filtered, predicted through a short miss, or dropped."""
        if not self.settings.enabled:
            return frame
        self.stats.frames += 1
        scale = np.array([frame.width_px, frame.height_px, frame.width_px], dtype=np.float64)
        if self._position_px is not None and not np.array_equal(scale, self._scale_px):
            self.reset()  # the image size changed: pixel states no longer apply
        self._scale_px = scale
        if self._position_px is not None and frame.t_s - self._last_measured_t_s > self.settings.drop_after_s:
            self.reset()
        if not frame.hands:
            return self._miss(frame)
        order = self._nearest_first(frame.hands)
        measured = order[0]
        z_px = np.asarray(measured.image) * scale
        if self._position_px is None:
            self._start(z_px, frame.t_s, measured)
            return self._emit(frame, measured, order[1:])
        self._predict_to(frame.t_s)
        innovation_px = z_px - self._position_px
        innovation_var_px2 = self._covariance[0, 0] + self.settings.measurement_noise_px**2
        jump_px = float(np.median(np.linalg.norm(innovation_px[:, :2], axis=1)))
        if jump_px > self.settings.gate_hand_sizes * _hand_size_px(self._position_px):
            self.stats.gated += 1
            self._gated_in_row += 1
            if self._gated_in_row < self.settings.gate_reset_frames:
                return self._miss(frame, others=order)
            self.stats.tracks_dropped += 1
            self._start(z_px, frame.t_s, measured)
            return self._emit(frame, measured, order[1:])
        self._gated_in_row = 0
        self._update(innovation_px, innovation_var_px2)
        self._last_measured_t_s = frame.t_s
        self._last_hand = measured
        self.stats.measurements += 1
        return self._emit(frame, measured, order[1:])

    def _start(self, z_px: np.ndarray, t_s: float, measured: HandObservation) -> None:
        self._position_px = z_px.copy()
        self._velocity_px_per_s = np.zeros_like(z_px)
        self._covariance = np.diag([self.settings.measurement_noise_px**2, _INITIAL_SPEED_STD_PX_PER_S**2])
        self._t_s = t_s
        self._last_measured_t_s = t_s
        self._gated_in_row = 0
        self._last_hand = measured
        self.stats.tracks_started += 1
        self.stats.measurements += 1

    def _predict_to(self, t_s: float) -> None:
        assert self._position_px is not None and self._velocity_px_per_s is not None
        dt_s = t_s - self._t_s
        if dt_s <= 0.0:
            return
        transition = np.array([[1.0, dt_s], [0.0, 1.0]])
        self._position_px = self._position_px + self._velocity_px_per_s * dt_s
        noise = white_noise_acceleration(dt_s, self.settings.process_noise_px_per_s2**2)
        self._covariance = transition @ self._covariance @ transition.T + noise
        self._t_s = t_s

    def _update(self, innovation_px: np.ndarray, innovation_var_px2: float) -> None:
        assert self._position_px is not None and self._velocity_px_per_s is not None
        gain = self._covariance[:, 0] / innovation_var_px2  # (2,): position and velocity gains
        self._position_px = self._position_px + gain[0] * innovation_px
        self._velocity_px_per_s = self._velocity_px_per_s + gain[1] * innovation_px
        self._covariance = self._covariance - np.outer(gain, self._covariance[0, :])

    def _nearest_first(self, hands: tuple[HandObservation, ...]) -> list[HandObservation]:
        """The hands with the one nearest the track first (MediaPipe's order when not tracking)."""
        if self._position_px is None or len(hands) == 1:
            return list(hands)
        centre = self._position_px[:, :2].mean(axis=0)
        distances = [
            float(np.linalg.norm((np.asarray(h.image)[:, :2] * self._scale_px[:2]).mean(axis=0) - centre))
            for h in hands
        ]
        ranked = sorted(range(len(hands)), key=distances.__getitem__)
        return [hands[i] for i in ranked]

    def _miss(self, frame: HandFrame, others: list[HandObservation] | None = None) -> HandFrame:
        """No usable measurement: report the predicted hand within max_prediction_s, else none.

        Past max_prediction_s the frame has no hand at all, the others too: hands[0] is the followed hand, and
        promoting another (never matched to the track, and farther from it than the one gated) would hand the loop
        someone else's hand as the user's (R2's F10). Only a new track (the gate's reset, or the track dropped)
        follows another hand.
        """
        rest = [] if others is None else others[1:]  # hands other than the rejected one pass unfiltered
        if self._position_px is None or self._last_hand is None:
            return _with_hands(frame, [])
        if frame.t_s - self._last_measured_t_s > self.settings.max_prediction_s:
            return _with_hands(frame, [])
        self._predict_to(frame.t_s)
        self.stats.predicted += 1
        return self._emit(frame, self._last_hand, rest)

    def _emit(self, frame: HandFrame, measured: HandObservation, others: list[HandObservation]) -> HandFrame:
        assert self._position_px is not None
        filtered = HandObservation(
            handedness=measured.handedness,
            score=measured.score,
            image=frozen_array(self._position_px / self._scale_px),
            world_m=measured.world_m,
        )
        return _with_hands(frame, [filtered, *others])


def white_noise_acceleration(dt_s: float, variance: float) -> np.ndarray:
    """Process noise of a position-velocity pair driven by white acceleration noise (filterpy's
    ``Q_discrete_white_noise(dim=2, dt, var)``)."""
    return variance * np.array([[dt_s**4 / 4.0, dt_s**3 / 2.0], [dt_s**3 / 2.0, dt_s**2]])


def _hand_size_px(landmarks_px: np.ndarray) -> float:
    """The hand's size: the diagonal of its landmarks' bounding box in the image plane, pixels."""
    extent = landmarks_px[:, :2].max(axis=0) - landmarks_px[:, :2].min(axis=0)
    return float(np.hypot(extent[0], extent[1]))


def _with_hands(frame: HandFrame, hands: list[HandObservation]) -> HandFrame:
    return HandFrame(
        t_s=frame.t_s,
        frame_index=frame.frame_index,
        width_px=frame.width_px,
        height_px=frame.height_px,
        hands=tuple(hands),
        source=frame.source,
    )
