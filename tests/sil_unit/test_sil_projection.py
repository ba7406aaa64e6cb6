"""Lateral error on paths that pass near themselves (oracle: brute force over every segment).

The circle maneuver's laps come back near its clothoid entry; a coarse search that keeps
only the nearest coarse vertex once reported 0.64 m for a car 0.01 m off the path.
"""

from __future__ import annotations

import numpy as np

from sil.scenario import maneuvers, metrics


def brute_force_distance(ref, px: np.ndarray, py: np.ndarray) -> np.ndarray:
    ax, ay = ref.x_m[:-1], ref.y_m[:-1]
    dx, dy = np.diff(ref.x_m), np.diff(ref.y_m)
    out = np.empty(px.size)
    for i, (x, y) in enumerate(zip(px, py, strict=True)):
        t = np.clip(((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
        out[i] = np.min(np.hypot(x - ax - t * dx, y - ay - t * dy))
    return out


def test_lateral_error_equals_brute_force_near_a_self_approaching_path() -> None:
    ref = maneuvers.build("circle").reference
    rng = np.random.default_rng(7)
    idx = rng.integers(0, ref.s_m.size, 400)
    px = ref.x_m[idx] + rng.normal(0.0, 0.3, idx.size)
    py = ref.y_m[idx] + rng.normal(0.0, 0.3, idx.size)
    e = metrics.lateral_error(ref, px, py)
    np.testing.assert_allclose(np.abs(e), brute_force_distance(ref, px, py), atol=1e-9)


def test_a_trace_follows_the_lap_it_is_on() -> None:
    """Oracle: the trace's own stations. A car 0.02 m left of a multi-lap circle, sampled
    every 10 ms along the path: later laps lie on the first and the lap's start meets the
    lead-in, so the nearest point's station jumps back; along the trace the station follows
    the car (within one sample's travel) and the lateral error stays 0.02 m."""
    man = maneuvers.build_circle(duration_s=45.0)  # more than two laps of a 50 m circle
    ref = man.reference
    s_true = np.arange(0.0, ref.s_m[-1] - 1.0, man.speed_mps * 0.01)
    x = np.interp(s_true, ref.s_m, ref.x_m)
    y = np.interp(s_true, ref.s_m, ref.y_m)
    hx = np.interp(s_true, ref.s_m, np.cos(ref.heading_rad))
    hy = np.interp(s_true, ref.s_m, np.sin(ref.heading_rad))
    x, y = x - 0.02 * hy, y + 0.02 * hx
    s_near, _ = metrics.project_to_path(ref, x, y)
    assert np.max(np.abs(s_near - s_true)) > 100.0  # the nearest point does jump laps
    s_along, e_along = metrics.project_to_path(ref, x, y, along=True)
    np.testing.assert_allclose(s_along, s_true, atol=0.2)
    np.testing.assert_allclose(e_along, 0.02, atol=2e-3)


def test_along_equals_nearest_on_a_path_that_never_meets_itself() -> None:
    """Oracle: the plain nearest-point projection; on the DLC the trace option changes nothing."""
    ref = maneuvers.build("dlc").reference
    rng = np.random.default_rng(3)
    s = np.sort(rng.uniform(0.0, ref.s_m[-1], 900))
    x = np.interp(s, ref.s_m, ref.x_m) + rng.normal(0.0, 0.5, s.size)
    y = np.interp(s, ref.s_m, ref.y_m) + rng.normal(0.0, 0.5, s.size)
    near = metrics.project_to_path(ref, x, y)
    along = metrics.project_to_path(ref, x, y, along=True)
    np.testing.assert_array_equal(near[0], along[0])
    np.testing.assert_array_equal(near[1], along[1])


def test_projection_in_blocks_equals_one_block(monkeypatch) -> None:
    """Oracle: the same projection with every point in one block (the search is per point,
    so splitting the points into blocks that bound the memory cannot change a result)."""
    from sil.scenario import geometry

    ref = maneuvers.build("circle", duration_s=60.0).reference
    rng = np.random.default_rng(3)
    k = rng.integers(0, ref.x_m.size, 700)
    x = ref.x_m[k] + rng.normal(0.0, 0.5, k.size)
    y = ref.y_m[k] + rng.normal(0.0, 0.5, k.size)
    x[5] = np.nan
    whole = geometry.project_to_path(ref, x, y, along=True)
    monkeypatch.setattr(geometry, "_BLOCK_ELEMENTS", 5000)  # blocks of a few points
    blocked = geometry.project_to_path(ref, x, y, along=True)
    for a, b in zip(whole, blocked, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_long_circles_first_points_find_their_own_lap() -> None:
    """Oracle: points 0.2 m left of a 10 min circle's own entry are 0.2 m off it (with the
    coarse vertices 40 m apart they found a later lap 8.6 m away)."""
    ref = maneuvers.build("circle", duration_s=600.0).reference
    k = np.arange(0, 400, 7)
    hx, hy = np.gradient(ref.x_m)[k], np.gradient(ref.y_m)[k]
    n = np.hypot(hx, hy)
    x = ref.x_m[k] - 0.2 * hy / n
    y = ref.y_m[k] + 0.2 * hx / n
    e = metrics.lateral_error(ref, x, y, along=True)
    np.testing.assert_allclose(e, 0.2, atol=0.01)
