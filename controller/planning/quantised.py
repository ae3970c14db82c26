"""What a rounded report says: a Tello velocity in whole dm/s is the truth plus noise, rounded to a cell.

A report y says only that the truth plus the report's noise lay within its cell: y +- half a step when the
drone rounds to the nearest, [y, y + step) above 0 and (y - step, y] below when it truncates toward zero
(then the cell of 0 is two steps wide). No source says which a real Tello does (docs/simulator.md): the
identifier tells them apart in flight (``RULES``). Its gain (``identifier.cell_likelihood_gain``) reads the
reports through this likelihood (an interval-censored Gaussian); the estimator's residual and the drift filter
read the cells' ends; the following guard reads each report's cell (``report_cells``) by the rule believed.
"""

from __future__ import annotations

import math
from typing import get_args

import numpy as np

from controller.choices import SpeedReportRounding
from controller.messages import FloatArray, Vector3

VELOCITY_STEP_MPS = 0.1  # the Tello reports vgx/vgy/vgz in whole dm/s
HALF_CELL_MPS = 0.5 * VELOCITY_STEP_MPS
# backend.sim.speed_report_rounding's values, the first the default
RULES: tuple[SpeedReportRounding, ...] = get_args(SpeedReportRounding)
ZERO_TOLERANCE_MPS = 1e-9  # a report this near 0 is the cell of 0 (reports are whole dm/s, in floats)


def report_cells(reported: Vector3, rule: str) -> tuple[Vector3, Vector3]:
    """The middle and the half width of each axis's cell of one report, by ``rule`` (plain floats: it runs at
    every report, in one call)."""
    if rule == "nearest":
        return reported, (HALF_CELL_MPS, HALF_CELL_MPS, HALF_CELL_MPS)
    middles, halves = [0.0, 0.0, 0.0], [VELOCITY_STEP_MPS, VELOCITY_STEP_MPS, VELOCITY_STEP_MPS]
    for axis, value in enumerate(reported):
        if value > ZERO_TOLERANCE_MPS:
            middles[axis], halves[axis] = value + HALF_CELL_MPS, HALF_CELL_MPS
        elif value < -ZERO_TOLERANCE_MPS:
            middles[axis], halves[axis] = value - HALF_CELL_MPS, HALF_CELL_MPS
    return (middles[0], middles[1], middles[2]), (halves[0], halves[1], halves[2])


def cell_ends(reported: FloatArray, rule: str) -> tuple[FloatArray, FloatArray]:
    """The lower and upper ends of each report's cell, by ``rule`` (elementwise)."""
    if rule == "nearest":
        return reported - HALF_CELL_MPS, reported + HALF_CELL_MPS
    lower = np.where(reported > ZERO_TOLERANCE_MPS, reported, reported - VELOCITY_STEP_MPS)
    upper = np.where(reported < -ZERO_TOLERANCE_MPS, reported, reported + VELOCITY_STEP_MPS)
    return lower, upper


def beyond_cells(predicted: Vector3, middle: Vector3, half_cell_mps: Vector3) -> Vector3:
    """How far each predicted value lies outside its report's cell (``middle`` +- ``half_cell_mps``), signed.

    Per axis ``p - min(max(p, r - half), r + half)``, written out with comparisons that pick as max() and min()
    pick (the same values, signed zeros included): it runs twice a telemetry sample, where calls are the cost.
    """
    (px, py, pz), (rx, ry, rz), (hx, hy, hz) = predicted, middle, half_cell_mps
    x = rx - hx if rx - hx > px else px
    y = ry - hy if ry - hy > py else py
    z = rz - hz if rz - hz > pz else pz
    x = rx + hx if rx + hx < x else x
    y = ry + hy if ry + hy < y else y
    z = rz + hz if rz + hz < z else z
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


def cell_moments(
    mean: FloatArray, variance: FloatArray, cell_lower: FloatArray, cell_upper: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The mean shift and the variance ratio of N(mean, variance) once it is known to lie in the reported cell.

    Returns (posterior mean - mean, posterior variance / variance), elementwise: the moments of the
    normal truncated to [cell_lower, cell_upper] (``cell_ends``).
    """
    sigma = np.sqrt(variance)
    lower = (cell_lower - mean) / sigma
    upper = (cell_upper - mean) / sigma
    log_mass = log_cell_mass(upper, lower)
    at_lower, at_upper = np.exp(log_phi(lower) - log_mass), np.exp(log_phi(upper) - log_mass)
    shift = at_lower - at_upper
    ratio = 1.0 + lower * at_lower - upper * at_upper - shift * shift
    return sigma * shift, np.clip(ratio, 0.0, 1.0)
