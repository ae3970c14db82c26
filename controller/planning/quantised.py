"""What a rounded report says: a Tello velocity in whole dm/s is the truth plus noise, rounded to a cell.

A report y says only that the truth plus the report's noise lay within y +- half a step. The identifier's
gain (``identifier.cell_likelihood_gain``) reads the reports through this likelihood (an interval-censored
Gaussian); the estimator's residual and the following guard read the cells' ends.
"""

from __future__ import annotations

import math

import numpy as np

from controller.messages import FloatArray, Vector3

VELOCITY_STEP_MPS = 0.1  # the Tello reports vgx/vgy/vgz in whole dm/s
HALF_CELL_MPS = 0.5 * VELOCITY_STEP_MPS


def beyond_cells(predicted: Vector3, reported: Vector3, half_cell_mps: float) -> Vector3:
    """How far each predicted value lies outside its report's cell (``reported`` +- ``half_cell_mps``), signed.

    Per axis ``p - min(max(p, r - half), r + half)``, written out with comparisons that pick as max() and min()
    pick (the same values, signed zeros included): it runs twice a telemetry sample, where calls are the cost.
    """
    (px, py, pz), (rx, ry, rz), half = predicted, reported, half_cell_mps
    x = rx - half if rx - half > px else px
    y = ry - half if ry - half > py else py
    z = rz - half if rz - half > pz else pz
    x = rx + half if rx + half < x else x
    y = ry + half if ry + half < y else y
    z = rz + half if rz + half < z else z
    return px - x, py - y, pz - z


def log_phi(z: FloatArray) -> FloatArray:
    """The standard normal density, in logs."""
    return np.asarray(-0.5 * z * z - 0.5 * math.log(2.0 * math.pi))


def log_cell_mass(upper: FloatArray, lower: FloatArray) -> FloatArray:
    """log(Phi(upper) - Phi(lower)) for upper > lower (standardised cell ends), accurate far in either tail."""
    flip = lower > 0.0  # on the upper tail, Phi(u) - Phi(l) = Phi(-l) - Phi(-u)
    high = np.where(flip, -lower, upper)
    low = np.where(flip, -upper, lower)
    from scipy import special  # here: the daemon imports this module for its constants, and scipy costs its start

    log_high, log_low = special.log_ndtr(high), special.log_ndtr(low)
    return np.asarray(log_high + np.log1p(-np.exp(np.minimum(log_low - log_high, -1e-300))))


def cell_moments(mean: FloatArray, variance: FloatArray, reported: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The mean shift and the variance ratio of N(mean, variance) once it is known to lie in the reported cell.

    Returns (posterior mean - mean, posterior variance / variance), elementwise: the moments of the
    normal truncated to [reported - half a step, reported + half a step].
    """
    sigma = np.sqrt(variance)
    lower = (reported - HALF_CELL_MPS - mean) / sigma
    upper = (reported + HALF_CELL_MPS - mean) / sigma
    log_mass = log_cell_mass(upper, lower)
    at_lower, at_upper = np.exp(log_phi(lower) - log_mass), np.exp(log_phi(upper) - log_mass)
    shift = at_lower - at_upper
    ratio = 1.0 + lower * at_lower - upper * at_upper - shift * shift
    return sigma * shift, np.clip(ratio, 0.0, 1.0)
