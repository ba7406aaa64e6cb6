"""The ECU's reading of a path's curvature: smoothing kernel and curvature rate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecu.motion import PathTracker, curvature_rate, smoothed_curvature
from ecu.reference import PathReference


def _path_with_curvature(s: np.ndarray, kappa: np.ndarray, speed_mps: float) -> PathReference:
    """A path whose heading and position integrate the given curvature (trapezoid rule)."""
    ds = np.diff(s)
    heading = np.concatenate(([0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)))
    x = np.concatenate(([0.0], np.cumsum(0.5 * (np.cos(heading[1:]) + np.cos(heading[:-1])) * ds)))
    y = np.concatenate(([0.0], np.cumsum(0.5 * (np.sin(heading[1:]) + np.sin(heading[:-1])) * ds)))
    return PathReference(s_m=s, x_m=x, y_m=y, heading_rad=heading, curvature_1pm=kappa,
                         speed_mps=np.full_like(s, speed_mps))


@pytest.mark.parametrize("passes", [1, 2, 3])
def test_smoothing_adds_the_kernel_variance_to_a_quadratic(passes: int) -> None:
    """Oracle: a centred kernel of variance V maps c s^2 to c (s^2 + V); a box of width W
    has V = W^2 / 12, n passes n W^2 / 12. No shift (no lag): a linear curvature is kept."""
    s = np.arange(0.0, 60.0, 0.001)
    v, window_s = 20.0, 0.1
    w = v * window_s
    c = 0.003
    out = smoothed_curvature(s, c * s**2, np.full_like(s, v), window_s, passes)
    inner = (s > 10.0) & (s < 50.0)
    assert out[inner] == pytest.approx(c * (s[inner] ** 2 + passes * w**2 / 12.0), rel=1e-6)
    lin = smoothed_curvature(s, 0.01 + 0.002 * s, np.full_like(s, v), window_s, passes)
    assert lin[inner] == pytest.approx(0.01 + 0.002 * s[inner], rel=1e-9)


def test_two_passes_turn_a_kink_into_a_continuous_curvature_acceleration() -> None:
    """Oracle: the curvature kink kappa = g max(s - s0, 0) (a clothoid starting at s0) under
    two boxes of width W is g times the second integral of the triangular kernel on
    [-W, W]: its rate is g F(s - s0), F the triangle's CDF, whose slope (the curvature's
    second derivative) is continuous (a triangle). One box leaves a ramp with kinks."""
    s = np.arange(0.0, 40.0, 0.001)
    v, window_s, g, s0 = 20.0, 0.1, 0.004, 20.0
    w = v * window_s
    kappa = g * np.maximum(s - s0, 0.0)
    two = curvature_rate(s, smoothed_curvature(s, kappa, np.full_like(s, v), window_s, 2))
    x = s - s0
    cdf = np.where(x <= -w, 0.0, np.where(x <= 0.0, (x + w) ** 2 / (2 * w**2),
                                          np.where(x <= w, 1.0 - (w - x) ** 2 / (2 * w**2), 1.0)))
    inner = (s > 5.0) & (s < 35.0)  # away from the path's ends, where the window is cut
    assert np.max(np.abs(two - g * cdf)[inner]) < 2e-3 * g
    # the curvature's second derivative: a triangle of peak g / W (continuous) with two
    # passes, a box of height g / W (steps at +-W/2) with one
    acc_two = np.gradient(two, s)[inner]
    one = curvature_rate(s, smoothed_curvature(s, kappa, np.full_like(s, v), window_s, 1))
    acc_one = np.gradient(one, s)[inner]
    assert np.max(acc_two) == pytest.approx(g / w, rel=1e-2)
    def jump(acc: np.ndarray) -> float:  # the largest change over 1 cm of path
        return float(np.max(np.abs(acc[10:] - acc[:-10])))

    assert jump(acc_two) < 0.02 * g / w
    assert jump(acc_one) > 0.9 * g / w


def test_curvature_rate_exact_on_a_quadratic_with_uneven_samples() -> None:
    """Oracle: second-order differences are exact for a quadratic, ends included."""
    rng = np.random.default_rng(5)
    s = np.cumsum(rng.uniform(0.05, 0.15, 400))
    rate = curvature_rate(s, 0.02 - 0.003 * s + 0.0004 * s**2)
    assert rate == pytest.approx(-0.003 + 0.0008 * s, rel=1e-9, abs=1e-12)


def test_tracker_curvature_rate_is_continuous_between_samples() -> None:
    """Oracle: a path of curvature kappa = a sin(2 pi s / P) (0.1 m samples) has the
    rate a (2 pi / P) cos(2 pi s / P). Read every 0.22 m (80 km/h, 10 ms) the tracker's
    rate stays within the interpolation's and the central difference's error of it, a
    fiftieth of what the slope of the interpolated curvature misses by (half a sample
    interval times d^2 kappa / ds^2), and its second differences period to period are
    those of the cosine."""
    ds, period_m, a = 0.1, 30.0, 0.01
    s = np.arange(0.0, 120.0 + ds / 2, ds)
    k = 2.0 * math.pi / period_m
    ref = _path_with_curvature(s, a * np.sin(k * s), 22.2)
    tr = PathTracker(ref)
    s_read = np.arange(20.0, 100.0, 0.222)
    read = []
    for sr in s_read:
        i = int(np.searchsorted(s, sr))
        w = (sr - s[i - 1]) / ds
        px = ref.x_m[i - 1] + w * (ref.x_m[i] - ref.x_m[i - 1])
        py = ref.y_m[i - 1] + w * (ref.y_m[i] - ref.y_m[i - 1])
        p = tr.project(float(px), float(py))
        read.append((p.s_m, p.dcurvature_ds))
    s_p, rate = np.array(read).T
    exact = a * k * np.cos(k * s_p)
    staircase_error = 0.5 * ds * a * k**2
    # interpolation (ds^2 / 8) plus the central difference (ds^2 / 6), times |d3 kappa/ds3|
    smooth_error = (1.0 / 8.0 + 1.0 / 6.0) * ds**2 * a * k**3
    assert smooth_error < 0.02 * staircase_error
    assert np.max(np.abs(rate - exact)) < 1.2 * smooth_error
    d2 = np.diff(rate, 2)
    assert np.max(np.abs(d2 - np.diff(exact, 2))) < 2.5 * smooth_error
