"""The compiled QP build against its readable reference.

Oracle: ``effectiveness_matrix``, ``force_time_constants`` and ``Objective.build`` (J_z and
J_d) called in turn on the same sanitised inputs, as the allocator did before the kernel.
Equal to rounding (numpy's SIMD cos/sin and libm's may differ in the last bit).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecu.allocation._qp_kernel import build_qp
from ecu.allocation.allocator import Allocator
from ecu.allocation.effectiveness import effectiveness_matrix
from ecu.allocation.objectives import force_time_constants

from .helpers import CAL

_arr = lambda n, lo, hi: st.lists(st.floats(lo, hi), min_size=n, max_size=n)  # noqa: E731


@pytest.mark.parametrize("objective", ["jz", "jd"])
@settings(max_examples=150, deadline=None)
@given(d=_arr(3, -2e4, 2e4), steer=_arr(4, -0.7, 0.7), fz=_arr(4, 100.0, 9000.0),
       mu=st.floats(0.05, 2.0), fp=_arr(8, -8000.0, 8000.0), vx=st.floats(-40.0, 60.0))
def test_build_qp_equals_the_reference_chain(objective, d, steer, fz, mu, fp, vx) -> None:
    alloc = Allocator(objective, "afv", CAL)
    obj = alloc.objective
    d, steer, fz, fp = map(np.array, (d, steer, fz, fp))
    out = {k: np.zeros(s) for k, s in (("M", (3, 8)), ("ms", (3, 8)), ("ds", 3),
                                        ("scale", 8), ("u_prev", 8), ("tau", 8), ("c", 8))}
    P = np.zeros((8, 8), order="F")
    build_qp(d, steer, fz, mu, fp, vx, alloc._a, alloc._b, alloc._track, alloc._dinv,
             alloc._relax_x, alloc._relax_y, *alloc._taus, alloc._brake_from_n, obj.q,
             obj.rho, obj.rate_gain,
             out["M"], out["ms"], out["ds"], out["scale"], out["u_prev"], out["tau"], P,
             out["c"])

    scale = np.empty(8)
    scale[0::2] = mu * fz
    scale[1::2] = scale[0::2]
    M = effectiveness_matrix(steer, alloc._a, alloc._b, alloc._track)
    ms = M * scale * alloc._dinv[:, None]
    ds = d * alloc._dinv
    u_prev = fp / scale
    tau = force_time_constants(*alloc._taus, alloc._relax_x, alloc._relax_y, vx, fp[0::2],
                               brake_from_n=alloc._brake_from_n)
    P_ref = np.zeros((8, 8), order="F")
    c_ref = np.zeros(8)
    obj.build(ms, ds, u_prev, scale, tau, P_ref, c_ref)
    for name, want in (("M", M), ("ms", ms), ("ds", ds), ("scale", scale),
                       ("u_prev", u_prev), ("tau", tau), ("c", c_ref)):
        np.testing.assert_allclose(out[name], want, rtol=1e-12, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(P, P_ref, rtol=1e-12, atol=1e-12)


def test_jz_has_no_rate_term_and_jd_has_one() -> None:
    assert Allocator("jz", "afv", CAL).objective.rate_gain == 0.0
    jd = Allocator("jd", "afv", CAL).objective
    assert jd.rate_gain == pytest.approx(CAL.k_d / CAL.demand_scale_n)


def _with_non_finite(rng: np.random.Generator, a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    for i in rng.choice(a.size, size=rng.integers(0, 3), replace=False):
        a[i] = rng.choice([np.nan, np.inf, -np.inf])
    return a


def test_guarded_build_equals_numpy_guards_then_build() -> None:
    """Oracle: the allocator's former numpy input guards (non-finite demand/force -> 0,
    angle -> 0, load -> fz_min, loads floored at fz_min) followed by ``build_qp``."""
    from ecu.allocation._qp_kernel import sanitise_and_build_qp

    from .helpers import random_inputs

    rng = np.random.default_rng(11)
    alloc = Allocator("jd", "afv", CAL)
    obj = alloc.objective
    fz_min = alloc._fz_min
    for _ in range(200):
        d, steer, fz, mu, fp, ci = random_inputs(rng)
        d, steer, fp = (_with_non_finite(rng, x) for x in (d, steer, fp))
        fz = _with_non_finite(rng, fz * rng.choice([1.0, 0.001], 4))
        vx = float(rng.choice([ci.vx_mps, np.nan]))
        ref = {k: np.zeros(s) for k, s in (("M", (3, 8)), ("ms", (3, 8)), ("ds", 3),
                                            ("scale", 8), ("u_prev", 8), ("tau", 8), ("c", 8))}
        got = {k: np.zeros_like(v) for k, v in ref.items()}
        P_ref = np.zeros((8, 8), order="F")
        P = np.zeros((8, 8), order="F")
        d_r = np.where(np.isfinite(d), d, 0.0)
        st_r = np.where(np.isfinite(steer), steer, 0.0)
        fz_r = np.maximum(np.where(np.isfinite(fz), fz, fz_min), fz_min)
        fp_r = np.where(np.isfinite(fp), fp, 0.0)
        build_qp(d_r, st_r, fz_r, mu, fp_r, vx if np.isfinite(vx) else 0.0, alloc._a,
                 alloc._b, alloc._track, alloc._dinv, alloc._relax_x, alloc._relax_y,
                 *alloc._taus, alloc._brake_from_n, obj.q, obj.rho, obj.rate_gain,
                 ref["M"], ref["ms"], ref["ds"], ref["scale"], ref["u_prev"], ref["tau"],
                 P_ref, ref["c"])
        sane = [np.zeros(3), np.zeros(4), np.zeros(4), np.zeros(8)]
        sanitise_and_build_qp(d, steer, fz, fp, mu, vx, fz_min, alloc._a, alloc._b,
                              alloc._track, alloc._dinv, alloc._relax_x, alloc._relax_y,
                              *alloc._taus, alloc._brake_from_n, obj.q, obj.rho,
                              obj.rate_gain, *sane, got["M"], got["ms"], got["ds"],
                              got["scale"], got["u_prev"], got["tau"], P, got["c"])
        for got_in, want_in in zip(sane, (d_r, st_r, fz_r, fp_r), strict=True):
            assert np.array_equal(got_in, want_in)
        for name, want in ref.items():
            assert np.array_equal(got[name], want), name
        assert np.array_equal(P, P_ref)


@pytest.mark.parametrize("constraint", ["box", "octagon", "circle", "afv"])
def test_rows_violation_and_polygons_equal_their_numpy_forms(constraint: str) -> None:
    """Oracle: G and h written block by block with numpy slicing, ``violation_reference``
    (numpy) for the half-plane residual, and ``polygons() * scale`` for the plots."""
    from ecu.allocation._qp_kernel import halfplane_violation
    from ecu.allocation.constraints import ConstraintSet

    from .helpers import random_inputs

    rng = np.random.default_rng(5)
    alloc = Allocator("jd", constraint, CAL)
    cs = alloc.constraint
    k = cs.rows_per_wheel
    for _ in range(50):
        d, steer, fz, mu, fp, ci = random_inputs(rng)
        alloc.solve(d, steer, fz, mu, fp, ci)
        G = np.zeros((4 * k, 8))
        for w in range(4):
            G[w * k:(w + 1) * k, 2 * w:2 * w + 2] = cs.normals[w]
        assert np.array_equal(alloc._G, G)
        assert np.array_equal(alloc._h, cs.offsets.reshape(-1))
        u = rng.uniform(-1.5, 1.5, 8)
        assert halfplane_violation(cs.normals, cs.offsets, u) == \
            ConstraintSet.violation_reference(cs, u)
        u[rng.integers(8)] = np.nan
        assert np.isnan(halfplane_violation(cs.normals, cs.offsets, u))
        scale = np.repeat(mu * fz, 2)
        polys = cs.polygons()
        if polys is None:
            assert cs.scaled_polygons(scale) is None
        else:
            assert np.array_equal(cs.scaled_polygons(scale), polys * scale[0::2, None, None])


def test_afv_guards_equal_the_reference_guards() -> None:
    """Oracle: ``prepare_reference`` (numpy guards: non-finite -> 0, bad period -> 10 ms)
    on inputs with NaN/inf entries, against the compiled guards + kernel."""
    from ecu.allocation import AfvConstraint

    from .helpers import random_inputs

    rng = np.random.default_rng(9)
    a, b = AfvConstraint(CAL), AfvConstraint(CAL)
    for _ in range(100):
        _, _, fz, mu, _, ci = random_inputs(rng)
        ci.torque_nm = _with_non_finite(rng, ci.torque_nm)
        ci.steer_rad = _with_non_finite(rng, ci.steer_rad)
        ci.wheel_speed_rad_s = _with_non_finite(rng, ci.wheel_speed_rad_s)
        ci.fx_prev_n = _with_non_finite(rng, ci.fx_prev_n)
        ci.vy_mps = float(rng.choice([ci.vy_mps, np.nan]))
        ci.period_s = float(rng.choice([ci.period_s, np.nan, -1.0]))
        a.prepare(fz, mu, ci)
        b.prepare_reference(fz, mu, ci)
        assert np.allclose(a.normals, b.normals, atol=1e-9)
        assert np.allclose(a.offsets, b.offsets, atol=1e-9)
        assert np.allclose(a.polygons(), b.polygons(), atol=1e-12)
        assert np.allclose(a.kappa_range, b.kappa_range, atol=1e-12)
