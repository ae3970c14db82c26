"""How good is a path: the seed's fit statistics against its own points, and the error against a known truth.

The seed judged its degree-7 ridge only by R², adjusted R² and RMSE (with n - m degrees of
freedom) against the raw points it was fitted to (thesis sec. 5.2); ``ridge_degree_table`` gives
the same numbers per axis for degrees 2..9. With a truth (``handpilot synth``), ``truth_errors``
measures what matters: metres from the true palm centre, before and after discounting position and
scale (``shape_rmse_m``, after the best similarity alignment).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.messages import FloatArray
from controller.trajectory.smoothing import arc_length_parameter, nested_ridge_fits, noise_sigma, single_thread_blas

AXES = ("x", "y", "z")
DEGREES = tuple(range(2, 10))


def fit_statistics(observed: FloatArray, fitted: FloatArray, coefficients: int) -> dict[str, list[float]]:
    """R², adjusted R² and RMSE (sqrt(SSE / (n - m))) per axis of ``fitted`` against ``observed``."""
    count = len(observed)
    residual = np.sum((observed - fitted) ** 2, axis=0)
    total = np.sum((observed - observed.mean(axis=0)) ** 2, axis=0)
    total = np.where(total > 0, total, np.finfo(float).tiny)
    freedom = max(count - coefficients, 1)
    r2 = 1.0 - residual / total
    adjusted = 1.0 - (count - 1) * residual / (freedom * total)
    rmse = np.sqrt(residual / freedom)
    return {"r2": r2.tolist(), "adj_r2": adjusted.tolist(), "rmse": rmse.tolist()}


def ridge_degree_table(
    position: FloatArray, lambda_: float = 1e-10, degrees: tuple[int, ...] = DEGREES
) -> dict[str, Any]:
    """The seed's table: per degree, the ridge on arc length's R², adjusted R² and RMSE per axis."""
    u = arc_length_parameter(position)
    with single_thread_blas():
        fits = nested_ridge_fits(u, position, degrees, lambda_)
    rows = [{"degree": degree, **fit_statistics(position, fits[degree], degree + 1)} for degree in degrees]
    return {"lambda": lambda_, "axes": list(AXES), "degrees": rows}


@dataclass(frozen=True, slots=True)
class TruthErrors:
    """Distances from the truth at the sample times, metres (or the estimate's units for a non-metric one)."""

    rmse_m: float
    max_error_m: float
    shape_rmse_m: float
    scale: float  # the similarity alignment's scale (truth units per estimate unit)

    def as_dict(self) -> dict[str, float]:
        return {
            "rmse_m": self.rmse_m,
            "max_error_m": self.max_error_m,
            "shape_rmse_m": self.shape_rmse_m,
            "scale": self.scale,
        }


def truth_at(t_s: FloatArray, truth_t_s: FloatArray, truth_m: FloatArray) -> FloatArray:
    """The truth linearly interpolated at ``t_s`` (exact at the frame times synth writes)."""
    return np.column_stack([np.interp(t_s, truth_t_s, truth_m[:, axis]) for axis in range(3)])


def similarity_align(source: FloatArray, target: FloatArray) -> tuple[float, FloatArray, FloatArray]:
    """Scale s, rotation R, translation t minimising |s R source + t - target| (Umeyama 1991)."""
    source_mean, target_mean = source.mean(axis=0), target.mean(axis=0)
    a, b = source - source_mean, target - target_mean
    covariance = b.T @ a / len(source)
    u, singular, vt = np.linalg.svd(covariance)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1.0
    rotation = u @ sign @ vt
    variance = float(np.mean(np.sum(a * a, axis=1)))
    scale = float(np.trace(np.diag(singular) @ sign) / variance) if variance > 0 else 1.0
    translation = target_mean - scale * rotation @ source_mean
    return scale, rotation, translation


def truth_errors(t_s: FloatArray, position: FloatArray, truth_t_s: FloatArray, truth_m: FloatArray) -> TruthErrors:
    """RMSE and max error against the truth, and the RMSE left after the best similarity alignment."""
    truth = truth_at(t_s, truth_t_s, truth_m)
    distance = np.linalg.norm(position - truth, axis=1)
    scale, rotation, translation = similarity_align(position, truth)
    aligned = scale * position @ rotation.T + translation
    shape = np.linalg.norm(aligned - truth, axis=1)
    return TruthErrors(
        rmse_m=float(np.sqrt(np.mean(distance**2))),
        max_error_m=float(distance.max()),
        shape_rmse_m=float(np.sqrt(np.mean(shape**2))),
        scale=scale,
    )


def smoothing_residuals(raw: FloatArray, smoothed: FloatArray) -> dict[str, list[float]]:
    """How far the smoothed path lies from the raw points per axis (RMS), and the noise measured on them."""
    return {
        "residual_rms": np.sqrt(np.mean((raw - smoothed) ** 2, axis=0)).tolist(),
        "noise_sigma": noise_sigma(raw).tolist(),
    }
