"""Smooth reference paths from a graph y = f(x): the building blocks of the cone courses.

The quintic smoothstep (C2: curvature continuous), sampling a graph uniformly in arc
length with its exact heading and curvature, the quintic lane change's peak curvature and
the length that gives a wanted one, and the reference car's body clearance to the gates.
The courses (``sil.scenario.courses``) are made of these; the circle integrates its own
curvature instead (``sil.scenario.free_maneuvers``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ecu.reference import PathReference
from sil.scenario.geometry import Lane, lane_excursion

PATH_DS_M = 0.1
FINE_DX_M = 0.01
_U_FINE = np.linspace(0.0, 1.0, 20001)

GraphFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def smoothstep5(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic smoothstep S(u) = 10u^3 - 15u^4 + 6u^5 clamped to [0, 1], with S', S''.

    S, S' and S'' are continuous, with S'(0) = S'(1) = S''(0) = S''(1) = 0.
    """
    u = np.asarray(u, dtype=float)
    inside = (u > 0.0) & (u < 1.0)
    uc = np.clip(u, 0.0, 1.0)
    s = uc**3 * (10.0 - 15.0 * uc + 6.0 * uc**2)
    d1 = np.where(inside, 30.0 * uc**2 * (1.0 - uc) ** 2, 0.0)
    d2 = np.where(inside, 60.0 * uc * (1.0 - uc) * (1.0 - 2.0 * uc), 0.0)
    return s, d1, d2


def path_from_graph(fn: GraphFn, x0: float, x1: float, speed_mps: float) -> PathReference:
    """Sample a path y = f(x) uniformly in arc length, with analytic heading and curvature.

    Arc length comes from integrating sqrt(1 + y'^2) on a 1 cm grid; heading is
    atan(y') and curvature y'' / (1 + y'^2)^1.5, both evaluated exactly at the
    sample points.
    """
    xf = np.arange(x0, x1 + 0.5 * FINE_DX_M, FINE_DX_M)
    _, d1, _ = fn(xf)
    speed = np.sqrt(1.0 + d1**2)
    sf = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(xf))))
    s = np.arange(0.0, sf[-1], PATH_DS_M)
    x = np.interp(s, sf, xf)
    y, y1, y2 = fn(x)
    return PathReference(
        s_m=s,
        x_m=x,
        y_m=y,
        heading_rad=np.arctan(y1),
        curvature_1pm=y2 / (1.0 + y1**2) ** 1.5,
        speed_mps=np.full_like(s, speed_mps),
    )


def footprint_clearance(
    fn: GraphFn, x0: float, x1: float, lanes: list[Lane], front: float, rear: float, width: float
) -> float:
    """Smallest clearance [m] of the reference car's body to any gate edge (negative: outside)."""

    x = np.arange(x0, x1, 0.05)
    y, y1, _ = fn(x)
    excursion = lane_excursion(x, y, np.arctan(y1), lanes, front, rear, width)
    return -float(np.max(excursion))


def quintic_peak_curvature(height_m: float, length_m: float) -> float:
    """Peak |curvature| [1/m] of y = h S(x / L), S the quintic smoothstep (graph curvature)."""
    _, d1, d2 = smoothstep5(_U_FINE)
    y1 = height_m * d1 / length_m
    y2 = height_m * d2 / length_m**2
    return float(np.max(np.abs(y2) / (1.0 + y1**2) ** 1.5))


def quintic_length_for_curvature(height_m: float, kappa_1pm: float) -> float:
    """Length L [m] of a quintic lane change of height h whose peak |curvature| is kappa.

    Peak curvature falls monotonically with L; bisection to 1e-9 m (the small-slope closed
    form L = sqrt(10 |h| / (sqrt(3) kappa)) brackets it from below).
    """
    lo = math.sqrt(10.0 * abs(height_m) / (math.sqrt(3.0) * kappa_1pm)) * 0.5
    hi = 4.0 * lo
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if quintic_peak_curvature(height_m, mid) > kappa_1pm:
            lo = mid
        else:
            hi = mid
    return hi
