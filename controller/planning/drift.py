"""The slow residual of the drone's horizontal velocity (drift, model error), learnt from rounded reports.

The reports are whole dm/s; a drift of a few mm/s shows only where a speed crosses a cell's edge a little
early or late. Per horizontal axis, ``DriftFilter`` is a Kalman filter on (offset, drift): the drift is a
first-order Gauss-Markov velocity (``DRIFT_STD_MPS``, ``DRIFT_TIME_CONSTANT_S``), the offset the position
it has carried the drone by. Each report updates the pair by the moments of the predicted velocity
truncated to the reported cell (the interval-censored Gaussian of ``quantised``; assumed density
filtering): a report deep inside its cell says almost nothing, one at an edge a little. Through the
covariance of offset and drift, a drift learnt now moves the offset too: the seconds flown on it before
it was known are corrected, not only the seconds after.
"""

from __future__ import annotations

import math

import numpy as np

from controller.messages import FloatArray
from controller.planning.quantised import REPORT_NOISE_MPS, cell_moments

# What the filter assumes of the drift: its spread and how long it keeps its direction (the simulator's
# default drift, our only figure for it; assumed larger, 0.003 m/s, it learnt model error as drift:
# 2.13 cm mean over the bench's 100 default-drift flights against 1.76; docs/planning.md).
DRIFT_STD_MPS = 0.002
DRIFT_TIME_CONSTANT_S = 10.0
MODEL_ERROR_FRACTION = 0.02  # the identified model's own error, a fraction of the modelled speed
AXES = 2  # right, forward (up is measured absolutely: the height)


class DriftFilter:
    """Offset and drift per horizontal axis; ``predict`` over time, ``update`` with each velocity report."""

    def __init__(self) -> None:
        self.offset_m = np.zeros(AXES)
        self.drift_mps = np.zeros(AXES)
        # Per axis: variances of offset and drift and their covariance (offset known exactly at the start).
        self._p_oo = np.zeros(AXES)
        self._p_od = np.zeros(AXES)
        self._p_dd = np.full(AXES, DRIFT_STD_MPS**2)

    def predict(self, dt_s: float) -> FloatArray:
        """Carry the pair ``dt_s`` on: the drift decays towards 0 and moves the offset as it does (returned)."""
        if dt_s <= 0.0:
            return np.zeros(AXES)
        keep = math.exp(-dt_s / DRIFT_TIME_CONSTANT_S)
        moved = DRIFT_TIME_CONSTANT_S * (1.0 - keep)  # offset gained per unit drift over dt_s
        step_m = moved * self.drift_mps
        self.offset_m = self.offset_m + step_m
        self.drift_mps = keep * self.drift_mps
        p_oo, p_od, p_dd = self._p_oo, self._p_od, self._p_dd
        self._p_oo = p_oo + 2.0 * moved * p_od + moved * moved * p_dd
        self._p_od = keep * (p_od + moved * p_dd)
        self._p_dd = keep * keep * p_dd + DRIFT_STD_MPS**2 * (1.0 - keep * keep)
        return np.asarray(step_m)

    def shift(self, offset_m: FloatArray) -> None:
        """Move the offset by what the reports carried the estimate (where the model is not believed)."""
        self.offset_m = self.offset_m + offset_m

    def update(self, modelled_mps: FloatArray, reported_mps: FloatArray, axes: FloatArray) -> None:
        """One report: ``modelled_mps`` the model's velocity without drift, ``reported_mps`` the rounded report,
        learnt on the ``axes`` (bool per horizontal axis) where the model is believed."""
        mean = modelled_mps + self.drift_mps
        variance = self._p_dd + REPORT_NOISE_MPS**2 + (MODEL_ERROR_FRACTION * modelled_mps) ** 2
        shift, ratio = cell_moments(mean, variance, reported_mps)
        learn = np.asarray(axes, dtype=bool)
        gain_o, gain_d = self._p_od / variance, self._p_dd / variance
        shrink = (1.0 - ratio) * variance
        self.offset_m = np.where(learn, self.offset_m + gain_o * shift, self.offset_m)
        self.drift_mps = np.where(learn, self.drift_mps + gain_d * shift, self.drift_mps)
        p_oo = self._p_oo - shrink * gain_o * gain_o
        p_od = self._p_od - shrink * gain_o * gain_d
        p_dd = self._p_dd - shrink * gain_d * gain_d
        self._p_oo = np.where(learn, p_oo, self._p_oo)
        self._p_od = np.where(learn, p_od, self._p_od)
        self._p_dd = np.where(learn, p_dd, self._p_dd)
