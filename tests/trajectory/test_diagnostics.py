"""Fit statistics as the seed computed them; errors against a truth, with and without position and scale."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controller.trajectory.diagnostics import fit_statistics, ridge_degree_table, similarity_align, truth_errors


def _curve() -> tuple[np.ndarray, np.ndarray]:
    t_s = np.linspace(0.0, 4.0, 121)
    return t_s, np.column_stack([0.1 * np.cos(t_s), 0.1 * np.sin(2 * t_s), 0.6 + 0.05 * t_s])


def test_that_fit_statistics_follow_the_seeds_formulas() -> None:
    observed = np.array([[1.0, 2.0, 0.0], [2.0, 2.5, 1.0], [3.0, 3.5, 0.0], [4.0, 4.0, 1.0], [5.0, 6.0, 0.0]])
    fitted = observed + np.array([[0.1, -0.1, 0.2]])
    stats = fit_statistics(observed, fitted, coefficients=2)
    sse = np.array([0.05, 0.05, 0.2])
    sst = np.sum((observed - observed.mean(axis=0)) ** 2, axis=0)
    assert np.allclose(stats["r2"], 1 - sse / sst)
    assert np.allclose(stats["adj_r2"], 1 - 4 * sse / (3 * sst))
    assert np.allclose(stats["rmse"], np.sqrt(sse / 3))


def test_that_the_ridge_table_improves_with_degree_on_a_curved_path() -> None:
    _, points = _curve()
    table = ridge_degree_table(points)
    degrees = [row["degree"] for row in table["degrees"]]
    assert degrees == list(range(2, 10))
    rmse_x = [row["rmse"][0] for row in table["degrees"]]
    assert rmse_x[-1] < 0.2 * rmse_x[0]


def test_that_similarity_alignment_recovers_a_known_transform() -> None:
    _, points = _curve()
    rotation = Rotation.from_euler("xyz", [10, -20, 30], degrees=True).as_matrix()
    moved = 1.3 * points @ rotation.T + np.array([0.1, -0.2, 0.3])
    scale, found, translation = similarity_align(points, moved)
    assert scale == pytest.approx(1.3)
    assert np.allclose(found, rotation) and np.allclose(translation, [0.1, -0.2, 0.3])


def test_that_a_scaled_copy_has_no_shape_error_but_a_position_error() -> None:
    t_s, points = _curve()
    errors = truth_errors(t_s, points * 0.9, t_s, points)
    assert errors.shape_rmse_m < 1e-9
    assert errors.rmse_m > 0.05 and errors.max_error_m >= errors.rmse_m
    assert errors.scale == pytest.approx(1 / 0.9)


def test_that_the_truth_is_interpolated_at_the_sample_times() -> None:
    t_s, points = _curve()
    errors = truth_errors(t_s[1:-1:2], points[1:-1:2], t_s, points)
    assert errors.rmse_m < 1e-12
