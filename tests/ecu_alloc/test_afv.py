"""Attainable force volume (eqs. 27-36, Table II): convexity, vertices, coverage, Fig. 6."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from ecu.allocation import AfvConstraint
from ecu.allocation.afv import convex_hull
from ecu.tire import brush_force, brush_forces

from .helpers import CAL, cruise_inputs, hull_area_qhull, polygon_area, random_inputs

CS, CA = CAL.cs_per_fz, CAL.ca_per_fz


def _build(afv: AfvConstraint, k_lo: float, k_hi: float, a_lo: float, a_hi: float,
           mu: float) -> tuple[np.ndarray, np.ndarray]:
    kl, kh, al, ah = (np.full(4, v) for v in (k_lo, k_hi, a_lo, a_hi))
    kap, alp = afv.slip_points(kl, kh, al, ah, mu)
    ux, uy = brush_forces(kap, alp, 1.0 / mu, mu, CS, CA)
    afv.set_points(ux, uy)
    return kap.copy(), alp.copy()


def _check_polygon(afv: AfvConstraint, kap: np.ndarray, alp: np.ndarray, box: tuple, mu: float,
                   fz: float) -> None:
    """Convex, every vertex a brush force of a slip point inside the box, >= 90 % coverage."""
    k_lo, k_hi, a_lo, a_hi = box
    poly = afv.polygons()[0]
    # convex and counter-clockwise: every consecutive edge pair turns left (or is padding)
    e = np.roll(poly, -1, axis=0) - poly
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    assert np.all(cross >= -1e-12)
    assert np.all(kap[0] >= k_lo - 1e-12) and np.all(kap[0] <= k_hi + 1e-12)
    assert np.all(alp[0] >= a_lo - 1e-12) and np.all(alp[0] <= a_hi + 1e-12)
    forces = np.array([brush_force(k, a, fz, mu, CS, CA) for k, a in zip(kap[0], alp[0],
                                                                          strict=True)])
    if afv.degenerate[0]:
        return
    for v in poly:  # each vertex is one of the brush forces (scalar model, in newtons)
        assert np.min(np.hypot(*(forces - v * mu * fz).T)) <= 1e-6 * mu * fz
    kk, aa = np.meshgrid(np.linspace(k_lo, k_hi, 61), np.linspace(a_lo, a_hi, 61))
    sx, sy = brush_forces(kk.ravel(), aa.ravel(), 1.0 / mu, mu, CS, CA)
    dense = hull_area_qhull(np.stack([sx, sy], 1))
    if dense > 1e-6:
        assert polygon_area(poly) >= 0.90 * dense


@settings(max_examples=60, deadline=None)
@given(k_lo=st.floats(-0.4, 0.4), k_w=st.floats(0.01, 0.5), a_lo=st.floats(-0.25, 0.25),
       a_w=st.floats(0.005, 0.2), mu=st.floats(0.3, 1.2), fz=st.floats(800, 8000))
# long lateral sliding arc at low mu: samples spaced in slip covered only ~89 % here
@example(k_lo=0.0, k_w=0.01, a_lo=0.0, a_w=0.1953125, mu=0.3125, fz=800.0)
@example(k_lo=0.0, k_w=0.5, a_lo=-0.1, a_w=0.005, mu=0.3125, fz=800.0)  # ~75 % before
# forces ~1e-14 apart beside the A1 corner: the absolute collinearity test dropped A1 (77 %)
@example(k_lo=-6.615586786835291e-16, k_w=0.5, a_lo=0.0, a_w=0.125, mu=1.0, fz=800.0)
def test_polygon_convex_vertices_attainable_and_covering(
    k_lo: float, k_w: float, a_lo: float, a_w: float, mu: float, fz: float
) -> None:
    """Oracle: the brush model (scalar form) at the slip points, and the convex hull (Qhull,
    independent) of 61 x 61 densely sampled attainable forces. Windows at least as wide as
    the controller's: eqs. (27)-(31) with +-500 Nm per 10 ms give a kappa window of
    2 * 500 * 0.01 / I_w * r / v = 0.113 at 22 m/s, 0.5 at 5 m/s (drawn up to 0.5); alpha
    2 x 0.5 deg per period, up to 0.2 rad here."""
    afv = AfvConstraint(CAL)
    box = (k_lo, k_lo + k_w, a_lo, a_lo + a_w)
    kap, alp = _build(afv, *box, mu)
    _check_polygon(afv, kap, alp, box, mu, fz)


def test_hull_keeps_a_corner_beside_near_duplicates() -> None:
    """Oracle: geometry: the corners of a thin-edged right triangle, its vertical edge
    perturbed by ~1e-14 in x (the noise of kappa_lo = -7e-16 beside kappa = 0), stay hull
    vertices; the near-duplicate is merged and the collinear mid-edge point dropped."""
    pts = [(0.0, 0.0), (-1.3e-14, 0.0), (-1.2e-14, -0.5), (-6e-15, -1.0), (0.0, -1.0),
           (1.0, 0.0), (0.5, -0.5)]
    hull = convex_hull(pts)
    for cx, cy in [(0.0, 0.0), (0.0, -1.0), (1.0, 0.0)]:
        assert min(math.hypot(x - cx, y - cy) for x, y in hull) <= 2e-14
    assert len(hull) <= 4 and polygon_area(np.array(hull)) >= 0.5 - 1e-12


def _category(afv: AfvConstraint) -> str:
    k_lo, k_hi = afv.kappa_range[0]
    a_lo, a_hi = afv.alpha_range[0]
    k_str = "straddle" if k_lo <= 0.0 <= k_hi else ("neg" if k_hi < 0 else "pos")
    a_str = "straddle" if a_lo <= 0.0 <= a_hi else ("pos" if a_lo > 0 else "neg")
    return {("straddle", "straddle"): "a", ("neg", "straddle"): "b",
            ("straddle", "pos"): "c", ("neg", "pos"): "d"}.get((k_str, a_str), "other")


@pytest.mark.parametrize(("category", "torque", "steer"), [
    ("a", 0.0, 0.0),          # cruising straight: both windows straddle zero
    ("b", -1000.0, 0.0),      # braking hard: kappa window below zero
    ("c", 0.0, -0.05),        # steered right at zero slip: alpha window above zero
    ("d", -1000.0, -0.05),    # braking and steered
])
def test_each_fig6_category(category: str, torque: float, steer: float) -> None:
    """Oracle: Fig. 6 (a)-(d) by the signs of the windows, eqs. (27)-(36) computed by hand
    for FL, and the polygon checks above; in (b)-(d) the forces keep the windows' signs."""
    afv = AfvConstraint(CAL)
    ci = cruise_inputs(torque=np.full(4, torque), steer=np.full(4, steer))
    afv.prepare(ci.fz_hat, 1.0, ci)
    assert _category(afv) == category
    # eqs. (27)-(31) by hand for FL: omega r = vx_w at kappa = 0
    vxw = 22.22 * math.cos(steer)
    t_hi = min(1250.0, torque + 500.0)
    k_hi = (0.01 * t_hi / CAL.wheel_inertia_kgm2) * CAL.wheel_radius_m / vxw
    assert math.isclose(afv.kappa_range[0, 1], k_hi, rel_tol=1e-9)
    assert math.isclose(afv.alpha_range[0, 1], -(steer - math.radians(0.5)), rel_tol=1e-9)
    fz = float(ci.fz_hat[0])
    kap, alp = afv._kappa.copy(), afv._alpha.copy()
    _check_polygon(afv, kap, alp, (*afv.kappa_range[0], *afv.alpha_range[0]), 1.0, fz)
    poly = afv.polygons()[0]
    if category in ("b", "d"):
        assert np.all(poly[:, 0] <= 1e-12)
    if category in ("c", "d"):
        assert np.all(poly[:, 1] <= 1e-12)


def test_degenerate_window_becomes_a_tiny_rectangle() -> None:
    """Oracle: geometry: a single slip point gives a square of half-width alloc_afv_inflate
    around its brush force; a segment gives a rectangle containing the segment."""
    afv = AfvConstraint(CAL)
    _build(afv, 0.02, 0.02, 0.01, 0.01, 1.0)
    assert afv.degenerate.all()
    u = np.array(brush_force(0.02, 0.01, 1.0, 1.0, CS, CA))
    assert math.isclose(polygon_area(afv.polygons()[0]), (2 * CAL.alloc_afv_inflate) ** 2,
                        rel_tol=1e-6)
    assert afv.violation(np.tile(u, 4)) <= 1e-12
    _build(afv, 0.0, 0.05, 0.0, 0.0, 1.0)  # alpha fixed: a segment along fx
    assert afv.degenerate.all()
    for k in np.linspace(0, 0.05, 11):
        assert afv.violation(np.tile(brush_force(k, 0.0, 1.0, 1.0, CS, CA), 4)) <= 1e-12


def test_compiled_kernel_equals_the_numpy_reference() -> None:
    """Oracle: the readable numpy/Python construction (prepare_reference) on random states."""
    rng = np.random.default_rng(2)
    a, b = AfvConstraint(CAL), AfvConstraint(CAL)
    for _ in range(200):
        _, _, fz, mu, _, ci = random_inputs(rng)
        a.prepare(fz, mu, ci)
        b.prepare_reference(fz, mu, ci)
        assert np.allclose(a.normals, b.normals, atol=1e-9)
        assert np.allclose(a.offsets, b.offsets, atol=1e-9)
        assert np.allclose(a.polygons(), b.polygons(), atol=1e-12)
        assert np.array_equal(a.degenerate, b.degenerate)


def test_kernel_vertices_are_exactly_the_brush_forces_of_its_slip_points() -> None:
    """Oracle: the scalar brush model ``ecu.tire.brush_u`` (tan of the slip angle taken per
    call): each vertex of a non-degenerate polygon is, bit for bit, the brush force of one of
    the 24 slip points the kernel reports (the kernel takes each distinct tan only once)."""
    from ecu.tire import brush_u

    rng = np.random.default_rng(5)
    afv = AfvConstraint(CAL)
    checked = 0
    for _ in range(100):
        _, _, fz, mu, _, ci = random_inputs(rng)
        afv.prepare(fz, mu, ci)
        kap, alp = afv._kappa, afv._alpha
        for w in range(4):
            if afv.degenerate[w]:
                continue
            forces = {brush_u(float(k), float(a), mu, CS, CA)
                      for k, a in zip(kap[w], alp[w], strict=True)}
            for v in afv.polygons()[w]:
                assert (float(v[0]), float(v[1])) in forces
            checked += 1
    assert checked > 300
