"""Smoothers keep every sample time, follow a clean path, drop noise; the RTS solve is the Kalman RTS smoother."""

from __future__ import annotations

import numpy as np
import pytest

from controller.choices import Smoothing
from controller.messages import Trajectory, frozen_array
from controller.profile import TrajectoryProfile
from controller.trajectory.smoothing import (
    _rts_axis,
    from_ray_coordinates,
    nested_ridge_fits,
    noise_sigma,
    ridge_design,
    ridge_fit,
    smooth,
    smooth_positions,
    to_ray_coordinates,
)


def _star(count: int = 240) -> tuple[np.ndarray, np.ndarray]:
    t_s = np.arange(count) / 30.0
    angles = -np.pi / 2 + np.arange(6) * 4 * np.pi / 5
    corners = 0.12 * np.column_stack([np.cos(angles), np.sin(angles)])
    u = np.linspace(0.0, 5.0, count)
    xy = np.column_stack([np.interp(u, np.arange(6), corners[:, a]) for a in range(2)])
    return t_s, np.column_stack([xy, 0.6 + 0.02 * np.sin(t_s)])


@pytest.mark.parametrize("smoothing", ["ridge", "spline", "rts"])
def test_that_smoothing_keeps_every_sample_time(smoothing: Smoothing) -> None:
    t_s, points = _star()
    raw = Trajectory(
        frozen_array(t_s), frozen_array(points), normal=frozen_array(np.tile([0.0, 0.0, -1.0], (len(t_s), 1)))
    )
    smoothed = smooth(raw, TrajectoryProfile(smoothing=smoothing))
    assert np.array_equal(smoothed.t_s, raw.t_s)
    assert smoothed.position_m.shape == raw.position_m.shape
    assert smoothed.normal is not None and np.allclose(np.linalg.norm(smoothed.normal, axis=1), 1.0)


@pytest.mark.parametrize("smoothing", ["spline", "rts"])
def test_that_a_clean_sharp_star_is_followed_closely(smoothing: Smoothing) -> None:
    t_s, points = _star()
    fitted = smooth_positions(t_s, points, TrajectoryProfile(smoothing=smoothing))
    assert np.abs(fitted - points).max() < 1e-3


def test_that_the_seeds_global_ridge_cannot_hold_a_star() -> None:
    t_s, points = _star()
    fitted = smooth_positions(t_s, points, TrajectoryProfile(smoothing="ridge"))
    assert np.abs(fitted - points).max() > 5e-3


@pytest.mark.parametrize("smoothing", ["spline", "rts"])
def test_that_noise_is_reduced(smoothing: Smoothing) -> None:
    t_s, points = _star(300)
    noisy = points + np.random.default_rng(1).normal(0.0, [0.001, 0.001, 0.006], points.shape)
    fitted = smooth_positions(t_s, noisy, TrajectoryProfile(smoothing=smoothing))
    raw_error = np.sqrt(np.mean(np.sum((noisy - points) ** 2, axis=1)))
    fitted_error = np.sqrt(np.mean(np.sum((fitted - points) ** 2, axis=1)))
    assert fitted_error < 0.6 * raw_error


def test_that_the_noise_estimate_finds_white_noise_under_a_smooth_signal() -> None:
    t_s = np.arange(600) / 30.0
    signal = np.column_stack([np.sin(t_s), np.cos(0.5 * t_s), 0.6 + 0.1 * t_s])
    noisy = signal + np.random.default_rng(2).normal(0.0, [0.001, 0.002, 0.004], signal.shape)
    assert noise_sigma(noisy) == pytest.approx([0.001, 0.002, 0.004], rel=0.15)


def test_that_the_ridge_matches_the_closed_form_least_squares_when_lambda_is_zero() -> None:
    u = np.linspace(0.0, 1.0, 50)
    values = np.column_stack([np.sin(3 * u), u**2, np.exp(u)])
    design = np.column_stack([np.ones_like(u), ridge_design(u, 5)])
    expected = design @ np.linalg.lstsq(design, values, rcond=None)[0]
    assert np.allclose(ridge_fit(u, values, 5, 0.0), expected, atol=1e-9)


def test_that_a_large_ridge_penalty_shrinks_the_fit_to_the_mean() -> None:
    u = np.linspace(0.0, 1.0, 50)
    values = np.column_stack([u, u, u])
    assert np.allclose(ridge_fit(u, values, 3, 1e9), values.mean(axis=0), atol=1e-6)


def test_that_ray_coordinates_round_trip() -> None:
    points = np.array([[0.1, -0.2, 0.5], [0.0, 0.3, 0.9]])
    assert np.allclose(from_ray_coordinates(to_ray_coordinates(points)), points)


def test_that_the_banded_solve_equals_filterpys_kalman_rts_smoother() -> None:
    from filterpy.kalman import KalmanFilter

    dt, jerk_psd, variance = 1.0 / 30.0, 4.0, 1e-4
    t_s = np.arange(80, dtype=np.float64) * dt
    values = np.sin(2 * t_s) + np.random.default_rng(3).normal(0.0, 0.01, len(t_s))
    kf = KalmanFilter(dim_x=3, dim_z=1)
    kf.F = np.array([[1, dt, dt * dt / 2], [0, 1, dt], [0, 0, 1]])
    kf.H = np.array([[1.0, 0.0, 0.0]])
    kf.R = np.array([[variance]])
    kf.Q = jerk_psd * np.array(
        [[dt**5 / 20, dt**4 / 8, dt**3 / 6], [dt**4 / 8, dt**3 / 3, dt**2 / 2], [dt**3 / 6, dt**2 / 2, dt]]
    )
    kf.x = np.zeros((3, 1))
    kf.P = np.eye(3) * 1e8  # diffuse start: the least-squares problem has no prior
    means, covariances, _, _ = kf.batch_filter(values[:, None, None])
    smoothed, *_ = kf.rts_smoother(means, covariances)
    assert np.allclose(_rts_axis(t_s, values, variance, jerk_psd), smoothed[:, 0, 0], atol=1e-6)


def test_that_the_nested_ridge_fits_equal_one_ridge_per_degree() -> None:
    u = np.sort(np.random.default_rng(4).uniform(0.0, 1.0, 300))
    values = np.column_stack([np.sin(6 * u), np.cos(3 * u), u**3]) + np.random.default_rng(5).normal(0, 0.01, (300, 3))
    fits = nested_ridge_fits(u, values, (2, 5, 9), 1e-4)
    for degree in (2, 5, 9):
        assert np.allclose(fits[degree], ridge_fit(u, values, degree, 1e-4), atol=1e-8)


LAZY_SCIPY_CHECK = """
import sys
import threadpoolctl
import controller.flight.daemon
assert not [name for name in sys.modules if name.startswith("scipy")], "scipy loaded with the daemon"
from controller.trajectory.smoothing import load_numerics, single_thread_blas
seen = {m["filepath"] for m in load_numerics().info() if m["user_api"] == "blas"}
loaded = {m["filepath"] for m in threadpoolctl.threadpool_info() if m["user_api"] == "blas"}
assert seen == loaded, (seen, loaded)
with single_thread_blas():
    assert all(m["num_threads"] == 1 for m in threadpoolctl.threadpool_info() if m["user_api"] == "blas")
"""


def test_that_scipy_loads_only_when_first_needed_and_its_blas_is_then_held_to_one_thread_too() -> None:
    """A fresh process: the daemon's import leaves scipy out; once loaded, every BLAS (scipy's own too) is limited."""
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "-c", LAZY_SCIPY_CHECK], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
