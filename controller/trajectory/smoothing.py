"""Smoothing the raw path without retiming it: every sample keeps its time (the drawing speed is part of the shot).

Three smoothers, chosen by ``TrajectoryProfile.smoothing``:
- ``ridge``: the seed's global fit, per axis a ridge regression on powers 1..degree of the normalised
  cumulative arc length (degree 7, lambda 1e-10 in the seed). One polynomial for the whole path: it
  cannot hold a spiral's turns or a star's corners.
- ``spline``: per axis a cubic smoothing spline in time whose smoothing factor is set from the
  noise measured on that axis (s = spline_smoothing x N x sigma^2, the discrepancy principle), so a
  clean path is followed closely and a noisy one is smoothed as much as its noise asks.
- ``rts``: per axis the Rauch-Tung-Striebel smoothed estimate of a constant-acceleration
  (white-jerk) Kalman model with the measured noise. It is computed as the equivalent least-squares
  problem over the whole path (the RTS mean is its solution), a banded linear system, so 60 s of
  samples cost well under a millisecond.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
from threadpoolctl import ThreadpoolController

from controller.errors import UsageError
from controller.messages import FloatArray, Trajectory, frozen_array
from controller.profile import TrajectoryProfile

NORMAL_HALF_WINDOW = 3  # samples either side when averaging palm normals
MIN_RAY_DEPTH_M = 0.05  # ray coordinates only for a path wholly in front of the camera


@functools.cache
def load_numerics() -> ThreadpoolController:
    """Import scipy's splines and banded solver (smoothing's and retiming's; 0.3-0.7 s, once per process) and its
    special functions (the identifier's cell likelihood, on the off-tick worker: imported there, they would
    hold the GIL a running loop needs), then find every BLAS loaded, scipy's own OpenBLAS among them (numpy
    has another), to limit their threads.

    scipy is imported where it is used, not with this module: scipy.interpolate is half of the daemon's
    import time, and the daemon calls this off its critical path, while it connects. A threadpool
    controller made before scipy is loaded would neither see nor limit scipy's BLAS.
    """
    import scipy.interpolate
    import scipy.linalg
    import scipy.special  # noqa: F401

    return ThreadpoolController()


def noise_sigma(values: FloatArray) -> FloatArray:
    """Per-column white-noise sigma, robustly from third differences (a smooth signal barely has any)."""
    if len(values) < 8:
        return np.zeros(values.shape[1])
    third = np.diff(values, n=3, axis=0)
    mad = np.median(np.abs(third - np.median(third, axis=0)), axis=0)
    return np.asarray(1.4826 * mad / np.sqrt(20.0), dtype=np.float64)


def arc_length_parameter(position_m: FloatArray) -> FloatArray:
    """Cumulative arc length normalised to [0, 1] (the seed's regression parameter)."""
    steps = np.linalg.norm(np.diff(position_m, axis=0), axis=1)
    cumulative = np.concatenate([[0.0], np.cumsum(steps)])
    total = cumulative[-1]
    return cumulative / total if total > 0 else np.linspace(0.0, 1.0, len(position_m))


def ridge_design(u: FloatArray, degree: int) -> FloatArray:
    """Columns u^1..u^degree."""
    return np.column_stack([u**power for power in range(1, degree + 1)])


def ridge_fit(u: FloatArray, values: FloatArray, degree: int, lambda_: float) -> FloatArray:
    """Fitted values of per-column ridge regressions on powers of ``u`` (intercept not penalised)."""
    design = ridge_design(u, degree)
    design_mean = design.mean(axis=0)
    values_mean = values.mean(axis=0)
    centred = design - design_mean
    augmented = np.vstack([centred, np.sqrt(lambda_) * np.eye(degree)])
    target = np.vstack([values - values_mean, np.zeros((degree, values.shape[1]))])
    coefficients, *_ = np.linalg.lstsq(augmented, target, rcond=None)
    return np.asarray(centred @ coefficients + values_mean, dtype=np.float64)


def nested_ridge_fits(
    u: FloatArray, values: FloatArray, degrees: tuple[int, ...], lambda_: float
) -> dict[int, FloatArray]:
    """Fitted values of ``ridge_fit`` for every degree at once, exactly, from one QR decomposition.

    The degree-k design is the first k columns of the highest degree's (powers of ``u``, centred), and
    its penalty rows are the first k of sqrt(lambda) I (the others are zero in those columns), so the
    first k columns of one QR of the augmented matrix span each degree's fit.
    """
    highest = max(degrees)
    design = ridge_design(u, highest)
    centred = design - design.mean(axis=0)
    augmented = np.vstack([centred, np.sqrt(lambda_) * np.eye(highest)])
    q, _ = np.linalg.qr(augmented)
    data_q = q[: len(u)]
    target = values - values.mean(axis=0)
    coordinates = data_q.T @ target  # (highest, axes): the penalty rows of the target are zero
    return {k: np.asarray(data_q[:, :k] @ coordinates[:k] + values.mean(axis=0), dtype=np.float64) for k in degrees}


def smooth_ridge(t_s: FloatArray, position_m: FloatArray, degree: int, lambda_: float) -> FloatArray:
    return ridge_fit(arc_length_parameter(position_m), position_m, degree, lambda_)


def smooth_spline(t_s: FloatArray, position_m: FloatArray, factor: float) -> FloatArray:
    """Per-axis cubic smoothing spline in time with s = factor x N x sigma^2 of that axis."""
    from scipy.interpolate import UnivariateSpline

    sigma = noise_sigma(position_m)
    count = len(t_s)
    columns = []
    for axis in range(3):
        with warnings.catch_warnings():  # FITPACK warns when s is near 0 (a clean path) and interpolates
            warnings.simplefilter("ignore", UserWarning)
            spline = UnivariateSpline(t_s, position_m[:, axis], k=3, s=factor * count * float(sigma[axis]) ** 2)
        columns.append(spline(t_s))
    return np.column_stack(columns)


def _rts_axis(t_s: FloatArray, values: FloatArray, measurement_var: float, jerk_psd: float) -> FloatArray:
    """RTS-smoothed positions of one axis: argmin of the white-jerk model's negative log-likelihood."""
    from scipy.linalg import solveh_banded

    count = len(t_s)
    dt = np.diff(t_s)
    # States are scaled (p, v*tau, a*tau^2) with tau the median step, to keep the system well conditioned.
    tau = float(np.median(dt))
    h = dt / tau
    transition = np.zeros((count - 1, 3, 3))
    transition[:, 0, 0] = transition[:, 1, 1] = transition[:, 2, 2] = 1.0
    transition[:, 0, 1] = transition[:, 1, 2] = h
    transition[:, 0, 2] = h * h / 2.0
    q = jerk_psd * tau**5
    # The inverse of the white-jerk process covariance q [[h^5/20, h^4/8, h^3/6], [h^4/8, h^3/3, h^2/2],
    # [h^3/6, h^2/2, h]], in closed form.
    weight = np.empty((count - 1, 3, 3))
    weight[:, 0, 0] = 720.0 / h**5
    weight[:, 0, 1] = weight[:, 1, 0] = -360.0 / h**4
    weight[:, 0, 2] = weight[:, 2, 0] = 60.0 / h**3
    weight[:, 1, 1] = 192.0 / h**3
    weight[:, 1, 2] = weight[:, 2, 1] = -36.0 / h**2
    weight[:, 2, 2] = 9.0 / h
    weight /= q
    weighted_transition = weight @ transition
    diagonal = np.zeros((count, 3, 3))
    diagonal[:, 0, 0] = 1.0 / measurement_var
    diagonal[:-1] += np.transpose(transition, (0, 2, 1)) @ weighted_transition
    diagonal[1:] += weight
    lower = -weighted_transition  # block (k+1, k)
    size = 3 * count
    band = np.zeros((6, size))
    for row in range(3):
        for column in range(row + 1):
            band[row - column, column::3] = diagonal[:, row, column]
    for row in range(3):
        for column in range(3):
            offset = 3 + row - column
            band[offset, column : size - 3 : 3] = lower[:, row, column]
    rhs = np.zeros(size)
    rhs[0::3] = values / measurement_var
    solution = solveh_banded(band, rhs, lower=True)
    return np.asarray(solution[0::3], dtype=np.float64)


def smooth_rts(t_s: FloatArray, position_m: FloatArray, jerk_sigma_mps3: float) -> FloatArray:
    """Per-axis RTS smoother; measurement noise measured from the data, jerk PSD = jerk_sigma^2 x 1 s."""
    sigma = noise_sigma(position_m)
    floor = 1e-5 * max(float(np.ptp(position_m, axis=0).max()), 1e-6)  # a clean path still needs a finite noise
    return np.column_stack(
        [
            _rts_axis(t_s, position_m[:, axis], max(float(sigma[axis]), floor) ** 2, jerk_sigma_mps3**2)
            for axis in range(3)
        ]
    )


def smooth_normals(normal: FloatArray) -> FloatArray:
    """Palm normals averaged over a few neighbours and renormalised."""
    kernel = np.ones(2 * NORMAL_HALF_WINDOW + 1)
    padded = np.pad(normal, ((NORMAL_HALF_WINDOW, NORMAL_HALF_WINDOW), (0, 0)), mode="edge")
    summed = np.column_stack([np.convolve(padded[:, axis], kernel, mode="valid") for axis in range(3)])
    norms = np.linalg.norm(summed, axis=1, keepdims=True)
    return np.asarray(summed / np.where(norms > 0, norms, 1.0), dtype=np.float64)


@contextmanager
def single_thread_blas() -> Iterator[None]:
    """BLAS on one thread for the small solves here: on a loaded 2-core machine a multi-threaded
    OpenBLAS spins and makes a 0.3 ms fit take 20-60 ms (and steals the control loop's core)."""
    with load_numerics().limit(limits=1, user_api="blas"):
        yield


def to_ray_coordinates(position_m: FloatArray) -> FloatArray:
    """Camera-frame points as (x/z, y/z, z): the image direction, measured finely, apart from the noisy depth."""
    z = position_m[:, 2:3]
    return np.hstack([position_m[:, :2] / z, z])


def from_ray_coordinates(ray: FloatArray) -> FloatArray:
    z = ray[:, 2:3]
    return np.hstack([ray[:, :2] * z, z])


def _smooth_axes(t_s: FloatArray, values: FloatArray, profile: TrajectoryProfile) -> FloatArray:
    if profile.smoothing == "spline":
        return smooth_spline(t_s, values, profile.spline_smoothing)
    return smooth_rts(t_s, values, profile.rts_process_noise_mps3)


def smooth_positions(
    t_s: FloatArray, position_m: FloatArray, profile: TrajectoryProfile, *, ray: bool | None = None
) -> FloatArray:
    """The profile's smoother applied to positions (N, 3) at times ``t_s``; same N out.

    ``ridge`` fits the camera axes as the seed did. ``spline`` and ``rts`` smooth a camera-frame path
    in ray coordinates (x/z, y/z, z) (``ray``; by default when every sample is at least
    MIN_RAY_DEPTH_M in front of the camera): a monocular pose's error lies mostly along the ray, so
    each coordinate gets its own measured noise, and the depth's larger noise is not spread into x
    and y.
    """
    if len(t_s) < profile.min_points or len(t_s) < 8:
        raise UsageError(
            f"cannot smooth a path of {len(t_s)} samples (at least {max(profile.min_points, 8)} needed)",
            "draw with the open palm for longer (a second or more)",
        )
    with single_thread_blas():
        if profile.smoothing == "ridge":
            return smooth_ridge(t_s, position_m, profile.ridge_degree, profile.ridge_lambda)
        if ray is None:
            ray = bool(np.all(position_m[:, 2] >= MIN_RAY_DEPTH_M))
        if ray:
            return from_ray_coordinates(_smooth_axes(t_s, to_ray_coordinates(position_m), profile))
        return _smooth_axes(t_s, position_m, profile)


def smooth(trajectory: Trajectory, profile: TrajectoryProfile, *, ray: bool | None = None) -> Trajectory:
    """The smoothed trajectory at the same sample times (normals averaged too); ``ray`` as in smooth_positions."""
    smoothed = smooth_positions(
        np.asarray(trajectory.t_s),
        np.asarray(trajectory.position_m),
        profile,
        ray=ray if trajectory.frame == "camera" else False,
    )
    normal = None if trajectory.normal is None else frozen_array(smooth_normals(np.asarray(trajectory.normal)), (-1, 3))
    return Trajectory(
        t_s=trajectory.t_s, position_m=frozen_array(smoothed, (-1, 3)), frame=trajectory.frame, normal=normal
    )
