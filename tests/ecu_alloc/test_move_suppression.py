"""Move suppression of the allocation on tires at their bound (``objectives.move_term``).

Oracles: the weight's definition at its exact boundaries on a hand-built box; the compiled
kernel against the numpy reference on every constraint set's real half-planes; with the
weight at zero the QP is the one without the term (and the allocation unchanged); the
allocator's solution against the closed-form minimiser of the physical objective, formed
independently in newtons as a stacked linear least-squares problem (numpy lstsq), where no
constraint is active; and the one-variable closed form u = (q m d + r a) / (q m^2 + r).
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from dbc.validate import InputError
from ecu.allocation._qp_kernel import add_move_term
from ecu.allocation.allocator import Allocator
from ecu.allocation.effectiveness import effectiveness_matrix
from ecu.allocation.objectives import force_time_constants, move_term
from ecu.calibration import Calibration

from .helpers import CAL, cruise_inputs, random_inputs


def _cal(weight: float, start: float = 0.9, radial: float = 0.0) -> Calibration:
    return dataclasses.replace(CAL, alloc_move_weight=weight, alloc_move_util_start=start,
                               alloc_move_radial_share=radial)


def _box() -> tuple[np.ndarray, np.ndarray]:
    n = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    return np.broadcast_to(n, (4, 4, 2)).copy(), np.ones((4, 4))


def _added(f_prev, scale_prev, scale, normals, offsets, w, u0, k):
    P = np.zeros((8, 8))
    c = np.zeros(8)
    move_term(f_prev, scale_prev, scale, normals, offsets, w, u0, k, P, c)
    return P, c


def test_weight_is_zero_up_to_the_start_and_full_at_the_limit() -> None:
    """u_0 = 0.8, anchors of utilisation 0.8 (the start), 0.9 (half-way), 1.0 (the limit)
    and 1.3 (beyond: clipped); the box |u_x|, |u_y| <= 1 gives the direction: with radial
    share 0 the block is r along the nearest edge and nothing across it, the linear part
    -2 r times the anchor's component along that edge."""
    normals, offsets = _box()
    scale = np.full(8, 1000.0)
    f_prev = np.array([800.0, 0.0, 0.0, -900.0, 600.0, 800.0, -1300.0, 0.0])
    P, c = _added(f_prev, np.zeros(8), scale, normals, offsets, 0.5, 0.8, 0.0)
    # wheel 0: p = 0.8 -> r = 0; wheel 1: p = 0.9 -> r = 0.25, nearest edge u_y = -1,
    # along x; wheel 2: p = 1, nearest edge u_y = 1 (slack 0.2 against 0.4) -> r = 0.5
    # along x; wheel 3: p = 1.3 -> r = 0.5, nearest edge u_x = -1, along y
    np.testing.assert_allclose(np.diag(P), [0.0, 0.0, 0.5, 0.0, 1.0, 0.0, 0.0, 1.0],
                               atol=1e-15)
    assert not (P - np.diag(np.diag(P))).any()
    np.testing.assert_allclose(c, [0, 0, 0, 0, -0.6, 0, 0, 0], atol=1e-15)
    just_below = np.array([np.nextafter(800.0, 0.0), 0, 0, 0, 0, 0, 0, 0.0])
    assert not _added(just_below, np.zeros(8), scale, normals, offsets, 0.5, 0.8, 0.0)[0].any()
    assert not _added(f_prev, np.zeros(8), scale, normals, offsets, 0.0, 0.8, 0.0)[0].any()
    # radial share 1: the full r I around the anchor, every direction alike
    P1, c1 = _added(f_prev, np.zeros(8), scale, normals, offsets, 0.5, 0.8, 1.0)
    np.testing.assert_allclose(np.diag(P1)[4:6], [1.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(c1[4:6], [-0.6, -0.8], atol=1e-15)


def test_anchor_is_the_previous_utilisation() -> None:
    """With the previous period's scale the anchor is f_prev / scale_prev: a tire that was
    on its bound is still on it when its load has changed (weight full), and the term holds
    it at that utilisation (c = -2 r a)."""
    normals, offsets = _box()
    f_prev = np.array([0.0, 2000.0] * 4)
    scale_prev = np.full(8, 2000.0)  # previous utilisation u_y = 1
    scale = np.full(8, 2500.0)       # the load has risen by a quarter
    P, c = _added(f_prev, scale_prev, scale, normals, offsets, 0.4, 0.9, 1.0)
    np.testing.assert_allclose(np.diag(P), [0.8] * 8, atol=1e-15)
    np.testing.assert_allclose(c[1::2], [-0.8] * 4, atol=1e-15)
    P0, _ = _added(f_prev, np.zeros(8), scale, normals, offsets, 0.4, 0.9, 1.0)
    assert not P0.any()  # measured against the new scale it is at 0.8: no term


@pytest.mark.parametrize("constraint", ["box", "octagon", "circle", "afv"])
def test_kernel_equals_the_reference(constraint: str) -> None:
    """``add_move_term`` against ``move_term`` on each set's real half-planes, random
    anchors in and beyond the ramp, random previous scales, radial shares 0, 0.3, 1."""
    rng = np.random.default_rng(21)
    alloc = Allocator("jd", constraint, _cal(0.0))
    cs = alloc.constraint
    for _ in range(60):
        d, steer, fz, mu, fp, ci = random_inputs(rng)
        alloc.solve(d, steer, fz, mu, fp, ci)
        scale = np.repeat(mu * fz, 2)
        scale_prev = scale * rng.choice([0.0, 0.8, 1.0, 1.2])
        f_prev = rng.uniform(-1.3, 1.3, 8) * scale
        w, u0, k = rng.uniform(0.0, 2.0), rng.uniform(0.0, 0.99), rng.choice([0.0, 0.3, 1.0])
        P0 = rng.normal(size=(8, 8))
        c0 = rng.normal(size=8)
        P_ref, c_ref = P0.copy(), c0.copy()
        move_term(f_prev, scale_prev, scale, cs.normals, cs.offsets, w, u0, k, P_ref, c_ref)
        P, c = np.asfortranarray(P0.copy()), c0.copy()
        add_move_term(f_prev, scale_prev, scale, cs.normals, cs.offsets, w, u0, k, P, c)
        np.testing.assert_allclose(P, P_ref, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(c, c_ref, rtol=1e-13, atol=1e-13)


def _textbook_p_c(alloc: Allocator, fp: np.ndarray, scale: np.ndarray, vx: float):
    """P = 2 (M~' Q M~ + rho I + V), c = -2 (M~' Q d~ + V u_prev): the QP without the term."""
    obj = alloc.objective
    tau = force_time_constants(*alloc._taus, alloc._relax_x, alloc._relax_y, vx, fp[0::2],
                               brake_from_n=alloc._brake_from_n)
    v = obj.rate_weights(scale, tau).copy()
    ms, ds = alloc._ms, alloc._ds
    P = 2.0 * (ms.T @ np.diag(obj.q) @ ms + obj.rho * np.eye(8) + np.diag(v))
    c = -2.0 * (ms.T @ (obj.q * ds) + v * fp / scale)
    return P, c


@pytest.mark.parametrize("objective", ["jz", "jd"])
def test_zero_weight_is_the_qp_without_the_term(objective: str) -> None:
    """Oracle: P and c by the textbook expression; and u_0 and the radial share change
    nothing when the weight is zero."""
    rng = np.random.default_rng(3)
    a0 = Allocator(objective, "afv", _cal(0.0, 0.2, 0.0))
    a1 = Allocator(objective, "afv", _cal(0.0, 0.95, 1.0))
    for _ in range(40):
        d, steer, fz, mu, fp, ci = random_inputs(rng)
        fp = fp * 1.4  # utilisations up to ~1.4: in and beyond the ramp
        r0 = a0.solve(d, steer, fz, mu, fp, ci)
        r1 = a1.solve(d, steer, fz, mu, fp, ci)
        assert np.array_equal(r0.f, r1.f)
        scale = np.repeat(mu * np.maximum(fz, a0._fz_min), 2)
        P, c = _textbook_p_c(a0, fp, scale, ci.vx_mps)
        np.testing.assert_allclose(a0._P, P, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a0._c, c, rtol=1e-12, atol=1e-12)


def _physical_rows(alloc: Allocator, d, steer, fz, mu, fp) -> tuple[np.ndarray, np.ndarray]:
    """argmin over f (newtons) of sum w^2 (d - M f)^2 + k_gamma^2 sum (f / (mu Fz))^2
    + k_d^2 sum (tau (f - fp))^2 + (m g)^2 sum_w r_w [(t_w . e_w)^2 + k (n_w . e_w)^2],
    e_w = (f_w - fp_w) / (mu Fz_w), r_w from the anchor's utilisation and, for the box,
    n_w the axis of its larger component (J_d's term only for jd), as stacked residual rows
    A f - b (J = ||A f - b||^2)."""
    cal = alloc.cal
    M = effectiveness_matrix(steer, cal.a_m, cal.b_m, cal.track_m)
    s = np.repeat(mu * fz, 2)
    w = np.array([cal.alloc_weight_fx, cal.alloc_weight_fy, cal.alloc_weight_mz])
    tau = force_time_constants(*alloc._taus, alloc._relax_x, alloc._relax_y, 0.0, fp[0::2],
                               brake_from_n=alloc._brake_from_n)
    kd = cal.k_d if alloc.objective.name == "jd" else 0.0
    mg = cal.demand_scale_n
    u0, k = cal.alloc_move_util_start, cal.alloc_move_radial_share
    rows = [w[:, None] * M, np.diag(cal.k_gamma / s), np.diag(kd * tau)]
    rhs = [w * d, np.zeros(8), kd * tau * fp]
    for wh in range(4):
        j = 2 * wh
        a = fp[j:j + 2] / s[j:j + 2]
        axis = int(np.argmax(np.abs(a)))
        p = float(np.hypot(a[0], a[1]))
        r = cal.alloc_move_weight * min(max((p - u0) / (1.0 - u0), 0.0), 1.0)
        n = np.eye(2)[axis]
        t = np.eye(2)[1 - axis]
        for vec, share in ((t, 1.0), (n, k)):
            row = np.zeros(8)
            row[j:j + 2] = mg * np.sqrt(r * share) / s[j] * vec
            rows.append(row[None, :])
            rhs.append(np.array([row @ fp]))
    return np.vstack(rows), np.concatenate(rhs)


_STEER = np.array([0.05, 0.05, 0.0, 0.0])
_FZ = np.array([3400.0, 2600.0, 3300.0, 2500.0])
# previous forces 0.91-0.93 of mu Fz on one axis of the box: inside the ramp
_UTIL = np.array([0.20, 0.93, 0.15, 0.92, -0.10, 0.93, 0.25, 0.91])


@pytest.mark.parametrize("objective", ["jz", "jd"])
@pytest.mark.parametrize(("weight", "radial"), [(0.0, 1.0), (0.003, 1.0), (0.03, 1.0),
                                                (0.3, 1.0), (0.003, 0.0), (0.03, 0.0)])
def test_allocation_is_the_closed_form_minimiser(objective: str, weight: float,
                                                 radial: float) -> None:
    """Where no constraint is active (the box, previous forces near it, a demand 0.7 times
    what they deliver, so that the optimum lies between them and the interior) piqp's
    allocation is the closed-form minimiser of the physical objective with the move term
    (lstsq on the stacked rows), to 1 N. Without the term, or with its radial
    share 0, the problem stays flat along part of the null space (the two fy of an axle,
    held only by rho = 2.7e-6) and piqp's tolerance leaves up to ~100 N there: then its
    objective must equal the minimum to 1e-7 (m g)^2, ten times piqp's eps_abs in the
    scaled objective."""
    alloc = Allocator(objective, "box", _cal(weight, radial=radial))
    rng = np.random.default_rng(7)
    fp = np.repeat(_FZ, 2) * _UTIL
    M = effectiveness_matrix(_STEER, CAL.a_m, CAL.b_m, CAL.track_m)
    for _ in range(5):
        d = 0.7 * (M @ fp) + rng.normal(0.0, [100.0, 100.0, 100.0])
        res = alloc.solve(d, _STEER, _FZ, 1.0, fp)
        assert res.fallback == "none"
        A, b = _physical_rows(alloc, d, _STEER, _FZ, 1.0, fp)
        want = np.linalg.lstsq(A, b, rcond=None)[0]
        assert np.abs(want / np.repeat(_FZ, 2)).max() < 0.995  # the box is inactive
        if weight * radial > 0.0:
            np.testing.assert_allclose(res.f, want, atol=1.0)
        else:
            j_got = float(np.sum((A @ res.f - b) ** 2))
            j_min = float(np.sum((A @ want - b) ** 2))
            assert j_min - 1e-6 <= j_got <= j_min + 1e-7 * CAL.demand_scale_n ** 2


def test_the_term_holds_wheels_at_the_limit_and_leaves_light_ones() -> None:
    """Weight 0 -> 0.3 (radial share 1): the g-weighted distance sum_w g_w |u_w - a_w|^2 of
    the allocation from its anchor falls monotonically (for a convex objective plus
    W sum_w g_w |u_w - a_w|^2 it is non-increasing in W); with every previous force far
    below the start the allocation is the same for every weight (the paper's objective)."""
    near = np.repeat(_FZ, 2) * _UTIL
    a = _UTIL
    p = np.hypot(a[0::2], a[1::2])
    g = np.repeat(np.clip((p - 0.9) / 0.1, 0.0, 1.0), 2)
    M = effectiveness_matrix(_STEER, CAL.a_m, CAL.b_m, CAL.track_m)
    d = M @ near + np.array([250.0, -200.0, 400.0])
    dist = []
    for weight in (0.0, 0.003, 0.03, 0.3):
        f = Allocator("jd", "box", _cal(weight, radial=1.0)).solve(d, _STEER, _FZ, 1.0,
                                                                    near).f
        dist.append(float(np.sum(g * (f / np.repeat(_FZ, 2) - a) ** 2)))
    assert all(y < x for x, y in itertools.pairwise(dist)), dist
    light = 0.4 * near
    d = M @ light + np.array([250.0, -200.0, 400.0])
    ci = cruise_inputs(vx=22.0, steer=_STEER, fx_prev=light[0::2], fz=_FZ)
    f0 = Allocator("jd", "afv", _cal(0.0)).solve(d, _STEER, _FZ, 1.0, light, ci).f
    for weight in (0.003, 0.3):
        f = Allocator("jd", "afv", _cal(weight)).solve(d, _STEER, _FZ, 1.0, light, ci).f
        assert np.array_equal(f, f0)


def test_one_variable_closed_form() -> None:
    """min q (d - m u)^2 + r (u - a)^2 has u* = (q m d + r a) / (q m^2 + r): the term's
    diagonal entry and linear part on one variable, with the demand part of a hand-built
    QP added, give exactly that minimiser -c / P."""
    normals, offsets = _box()
    q, m, d = 1.0, 0.7, 0.3
    a = 0.95  # anchor on wheel 0's x axis: p = 0.95, u_0 = 0.9 -> g = 0.5
    P = np.zeros((8, 8))
    c = np.zeros(8)
    P[0, 0] = 2.0 * q * m * m
    c[0] = -2.0 * q * m * d
    f_prev = np.array([a, 0, 0, 0, 0, 0, 0, 0.0])
    move_term(f_prev, np.zeros(8), np.ones(8), normals, offsets, 0.4, 0.9, 1.0, P, c)
    r = 0.4 * 0.5
    assert -c[0] / P[0, 0] == pytest.approx((q * m * d + r * a) / (q * m * m + r), rel=1e-14)


def test_calibration_key_default_and_range(tmp_path) -> None:
    """A calibration TOML without the keys has the term off; u_0 must be below 1."""
    from ecu.calibration import _HERE  # the shipped presets

    src = (_HERE / "default.toml").read_text()
    lines = [ln for ln in src.splitlines() if not ln.startswith("alloc_move_")]
    p = tmp_path / "old.toml"
    p.write_text("\n".join(lines) + "\n")
    assert Calibration.load(p).alloc_move_weight == 0.0
    body = "\n".join(lines).replace("[allocation]\n", "[allocation]\nalloc_move_util_start = 1.0\n")
    p.write_text(body + "\n")
    with pytest.raises(InputError, match="alloc_move_util_start"):
        Calibration.load(p)
    with pytest.raises(ValueError, match="alloc_move_util_start"):
        Allocator("jd", "afv", _cal(0.1, start=1.0))


@pytest.mark.parametrize("objective", ["jz", "jd"])
def test_extrapolated_anchor_is_the_second_difference(objective: str) -> None:
    """Oracle: three cycles by hand. With extrapolation x the allocator's P and c are the
    QP without the term (textbook) plus ``move_term`` on the anchor
    a = a1 + x (a1 - a2), a1 = f_prev / scale_prev, a2 = the f_prev before it over its
    scale (as forces at scale_prev); x = 0 is the first-difference anchor a1; the first
    cycle with a previous scale but no second one uses a1."""
    rng = np.random.default_rng(17)
    for x in (0.0, 0.5, 1.0):
        cal = dataclasses.replace(_cal(0.3, 0.5, 0.0), alloc_move_extrapolation=x)
        alloc = Allocator(objective, "afv", cal)
        cs = alloc.constraint
        hist: list[tuple[np.ndarray, np.ndarray]] = []
        for k in range(4):
            d, steer, fz, mu, fp, ci = random_inputs(rng)
            fp = fp * 1.4
            alloc.solve(d, steer, fz, mu, fp, ci)
            scale = np.repeat(mu * np.maximum(fz, alloc._fz_min), 2)
            P, c = _textbook_p_c(alloc, fp, scale, ci.vx_mps)
            if k >= 2:
                s1 = hist[-1][1]
                a1 = fp / s1
                a2 = hist[-1][0] / hist[-2][1]
                anchor, sp = (a1 + x * (a1 - a2)) * s1, s1
            elif k == 1:
                anchor, sp = fp, hist[-1][1]
            else:
                anchor, sp = fp, np.zeros(8)
            move_term(anchor, sp, scale, cs.normals, cs.offsets, 0.3, 0.5, 0.0, P, c)
            np.testing.assert_allclose(alloc._P, P, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(alloc._c, c, rtol=1e-12, atol=1e-12)
            hist.append((fp, scale))
