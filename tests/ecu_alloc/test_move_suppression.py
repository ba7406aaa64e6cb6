"""Move suppression of the allocation: r_w ||u_w - u_prev_w||^2 on tires near their limit.

Oracles: the weight's definition at its exact boundaries; with the weight at zero the QP
(and its solution) is the one without the term; the allocator's solution against the
closed-form minimiser of the physical objective, formed independently in newtons as a
stacked linear least-squares problem (numpy lstsq), where no constraint is active; and the
one-wheel closed form u = (q m d + r u_prev) / (q m^2 + r) of a hand-built scalar problem.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dbc.validate import InputError
from ecu.allocation._qp_kernel import build_qp
from ecu.allocation.allocator import Allocator
from ecu.allocation.effectiveness import effectiveness_matrix
from ecu.allocation.objectives import Objective, force_time_constants, move_weights
from ecu.calibration import Calibration

from .helpers import CAL, cruise_inputs, random_inputs

_arr = lambda n, lo, hi: st.lists(st.floats(lo, hi), min_size=n, max_size=n)  # noqa: E731


def _cal(weight: float, start: float = 0.9, radial: float = 1.0) -> Calibration:
    return dataclasses.replace(CAL, alloc_move_weight=weight, alloc_move_util_start=start,
                               alloc_move_radial_share=radial)


def test_weight_is_zero_up_to_the_start_and_full_at_the_limit() -> None:
    """Exact boundaries of g(p) = clip((p - u0) / (1 - u0), 0, 1), per wheel, both axes."""
    u0 = 0.8
    # wheel utilisations 0.8 (the start), 0.9 (half-way), 1.0 (the limit), 1.3 (beyond)
    u_prev = np.array([0.8, 0.0, 0.0, -0.9, 0.6, 0.8, -1.3, 0.0])
    r = move_weights(u_prev, 0.5, u0)
    np.testing.assert_allclose(r, [0.0, 0.0, 0.25, 0.25, 0.5, 0.5, 0.5, 0.5], atol=1e-15)
    below = np.nextafter(0.8, 0.0)
    assert move_weights(np.array([below, 0, 0, 0, 0, 0, 0, 0.0]), 0.5, u0)[0] == 0.0
    assert move_weights(np.array([0.85, 0, 0, 0, 0, 0, 0, 0.0]), 0.5, u0)[0] > 0.0
    assert not move_weights(u_prev, 0.0, u0).any()


def test_shipped_value_and_files_without_the_key(tmp_path) -> None:
    """A calibration TOML without the key has the term off; util_start must be below 1."""
    from ecu.calibration import _HERE  # the shipped presets

    src = (_HERE / "default.toml").read_text()
    lines = [ln for ln in src.splitlines() if not ln.startswith("alloc_move_")]
    p = tmp_path / "old.toml"
    p.write_text("\n".join(lines) + "\n")
    old = Calibration.load(p)
    assert old.alloc_move_weight == 0.0
    bad = src.replace("[allocation]\n", "[allocation]\nalloc_move_util_start = 1.0\n", 1)
    bad = "\n".join(ln for ln in bad.splitlines()
                    if not ln.startswith("alloc_move_util_start = 0"))
    p.write_text(bad + "\n")
    with pytest.raises(InputError, match="alloc_move_util_start"):
        Calibration.load(p)


def _reference_p_c(ms, ds, u_prev, v, q, rho):
    """P = 2 (M~' Q M~ + rho I + V), c = -2 (M~' Q d~ + V u_prev): the QP without the term."""
    P = 2.0 * (ms.T @ np.diag(q) @ ms + rho * np.eye(8) + np.diag(v))
    c = -2.0 * (ms.T @ (q * ds) + v * u_prev)
    return P, c


@pytest.mark.parametrize("objective", ["jz", "jd"])
def test_zero_weight_is_the_qp_without_the_term(objective: str) -> None:
    """Oracle: P and c formed by the textbook expression without any move term; and the
    solution of the whole allocation unchanged by u0 when the weight is zero."""
    rng = np.random.default_rng(3)
    a0 = Allocator(objective, "afv", _cal(0.0, 0.2))
    a1 = Allocator(objective, "afv", _cal(0.0, 0.95))
    for _ in range(40):
        d, steer, fz, mu, fp, ci = random_inputs(rng)
        fp = fp * 1.4  # utilisations up to ~1.4: in and beyond the ramp
        r0 = a0.solve(d, steer, fz, mu, fp, ci)
        r1 = a1.solve(d, steer, fz, mu, fp, ci)
        assert np.array_equal(r0.f, r1.f)
        obj = a0.objective
        tau = force_time_constants(*a0._taus, a0._relax_x, a0._relax_y, ci.vx_mps, fp[0::2],
                                   brake_from_n=a0._brake_from_n)
        scale = np.repeat(mu * np.maximum(fz, a0._fz_min), 2)
        v = obj.rate_weights(scale, tau).copy()
        P, c = _reference_p_c(a0._ms, a0._ds, fp / scale, v, obj.q, obj.rho)
        np.testing.assert_allclose(a0._P, P, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a0._c, c, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("objective", ["jz", "jd"])
@settings(max_examples=100, deadline=None)
@given(d=_arr(3, -2e4, 2e4), steer=_arr(4, -0.7, 0.7), fz=_arr(4, 100.0, 9000.0),
       mu=st.floats(0.05, 2.0), fp=_arr(8, -1.2, 1.2), vx=st.floats(-40.0, 60.0),
       weight=st.floats(0.0, 1.0), start=st.floats(0.0, 0.99),
       radial=st.sampled_from([0.0, 0.3, 1.0]), load_ratio=st.floats(0.7, 1.3),
       first=st.booleans())
def test_kernel_equals_the_reference_with_the_term(objective, d, steer, fz, mu, fp, vx, weight,
                                                   start, radial, load_ratio, first) -> None:
    """The compiled build against ``Objective.build`` with the move term on (previous forces
    drawn as utilisations, so every part of the ramp is hit; the previous period's loads
    differ from this one's by load_ratio, or there is no previous period)."""
    alloc = Allocator(objective, "afv", _cal(weight, start, radial))
    obj = alloc.objective
    d, steer, fz = map(np.array, (d, steer, fz))
    scale_prev = np.zeros(8) if first else np.repeat(mu * fz * load_ratio, 2)
    fp = np.array(fp) * (np.repeat(mu * fz, 2) if first else scale_prev)
    out = {k: np.zeros(s) for k, s in (("M", (3, 8)), ("ms", (3, 8)), ("ds", 3),
                                        ("scale", 8), ("u_prev", 8), ("tau", 8), ("c", 8))}
    P = np.zeros((8, 8), order="F")
    build_qp(d, steer, fz, mu, fp, vx, alloc._a, alloc._b, alloc._track, alloc._dinv,
             alloc._relax_x, alloc._relax_y, *alloc._taus, alloc._brake_from_n, obj.q,
             obj.rho, obj.rate_gain, obj.move_weight, obj.move_util_start,
             obj.move_radial_share, scale_prev,
             out["M"], out["ms"], out["ds"], out["scale"], out["u_prev"], out["tau"], P,
             out["c"])
    scale = np.repeat(mu * fz, 2)
    M = effectiveness_matrix(steer, alloc._a, alloc._b, alloc._track)
    ms = M * scale * alloc._dinv[:, None]
    tau = force_time_constants(*alloc._taus, alloc._relax_x, alloc._relax_y, vx, fp[0::2],
                               brake_from_n=alloc._brake_from_n)
    P_ref = np.zeros((8, 8), order="F")
    c_ref = np.zeros(8)
    anchor = fp / scale if first else fp / scale_prev
    obj.build(ms, d * alloc._dinv, fp / scale, scale, tau, P_ref, c_ref, u_move=anchor)
    np.testing.assert_allclose(out["c"], c_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(P, P_ref, rtol=1e-12, atol=1e-12)


def _physical_minimiser(alloc: Allocator, d, steer, fz, mu, fp, vx) -> np.ndarray:
    """argmin over f (newtons) of sum w^2 (d - M f)^2 + k_gamma^2 sum (f / (mu Fz))^2
    + k_d^2 sum (tau (f - fp))^2 + (m g)^2 sum_w r_w [(t_w . e_w)^2 + k (n_w . e_w)^2]
    with e_w = (f_w - fp_w) / (mu Fz_w), n_w along fp_w, t_w across it (J_d's term only for
    jd), by lstsq on the stacked residual rows."""
    cal = alloc.cal
    M = effectiveness_matrix(steer, cal.a_m, cal.b_m, cal.track_m)
    s = np.repeat(mu * fz, 2)
    w = np.array([cal.alloc_weight_fx, cal.alloc_weight_fy, cal.alloc_weight_mz])
    tau = force_time_constants(*alloc._taus, alloc._relax_x, alloc._relax_y, vx, fp[0::2],
                               brake_from_n=alloc._brake_from_n)
    kd = cal.k_d if alloc.objective.name == "jd" else 0.0
    r = move_weights(fp / s, cal.alloc_move_weight, cal.alloc_move_util_start)
    mg = cal.demand_scale_n
    rows = [w[:, None] * M, np.diag(cal.k_gamma / s), np.diag(kd * tau)]
    rhs = [w * d, np.zeros(8), kd * tau * fp]
    for wh in range(4):
        j = 2 * wh
        n = fp[j:j + 2] / np.hypot(fp[j], fp[j + 1])
        t = np.array([-n[1], n[0]])
        for vec, share in ((t, 1.0), (n, cal.alloc_move_radial_share)):
            row = np.zeros(8)
            row[j:j + 2] = mg * np.sqrt(r[j] * share) / s[j] * vec
            rows.append(row[None, :])
            rhs.append(np.array([row @ fp]))
    return np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]


@pytest.mark.parametrize("objective", ["jz", "jd"])
@pytest.mark.parametrize("weight", [0.0, 0.003, 0.03, 0.3])
@pytest.mark.parametrize("radial", [0.0, 1.0])
def test_allocation_is_the_closed_form_minimiser(objective: str, weight: float,
                                                 radial: float) -> None:
    """Where no constraint is active (the box, previous forces at 0.92-0.97 of mu Fz along
    the diagonal, a demand they nearly deliver) piqp's allocation is the closed-form
    minimiser of the physical objective with the move term, to 1 N (without the term the
    problem is flat along the null space, rho = 2.7e-6, and piqp's tolerance leaves a few
    newtons there: 5 N)."""
    alloc = Allocator(objective, "box", _cal(weight, radial=radial))
    rng = np.random.default_rng(7)
    steer = np.array([0.05, 0.05, 0.0, 0.0])
    fz = np.array([3400.0, 2600.0, 3300.0, 2500.0])
    mu = 1.0
    fp = np.repeat(mu * fz, 2) * np.array([0.66, 0.67, 0.68, 0.65, -0.65, 0.69, -0.67, 0.67])
    M = effectiveness_matrix(steer, CAL.a_m, CAL.b_m, CAL.track_m)
    for _ in range(5):
        d = M @ fp + rng.normal(0.0, [300.0, 300.0, 300.0])
        res = alloc.solve(d, steer, fz, mu, fp)
        assert res.fallback == "none"
        u = res.f / np.repeat(mu * fz, 2)
        assert np.abs(u).max() < 0.99  # the box is inactive: the closed form applies
        want = _physical_minimiser(alloc, d, steer, fz, mu, fp, vx=0.0)
        np.testing.assert_allclose(res.f, want, atol=1.0 if weight > 0.0 else 5.0)


def test_scalar_closed_form() -> None:
    """A hand-built one-variable problem: min q (d - m u)^2 + r (u - u_prev)^2 has
    u* = (q m d + r u_prev) / (q m^2 + r); ``Objective.build`` with rho = 0 and the term's
    weight r gives a P, c whose minimiser -c / P is exactly that (per variable, on a
    diagonal M~ of one demand row)."""
    obj = Objective(0.0, np.array([1.0, 1.0, 1.0]), 1.0, 1.0, move_weight=0.4,
                    move_util_start=0.5)
    ms = np.zeros((3, 8))
    ms[0, 0] = 0.7  # only u_0 acts, on the first demand row
    ds = np.array([0.3, 0.0, 0.0])
    u_prev = np.array([0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # g = (0.9 - 0.5) / 0.5
    P = np.zeros((8, 8), order="F")
    c = np.zeros(8)
    obj.build(ms, ds, u_prev, np.ones(8), np.zeros(8), P, c)
    q, m, d, r = 1.0, 0.7, 0.3, 0.4 * 0.8
    want = (q * m * d + r * 0.9) / (q * m * m + r)
    assert -c[0] / P[0, 0] == pytest.approx(want, rel=1e-14)
    # with the previous force below the start the term vanishes: u* = d / m
    u_prev[0] = 0.5
    obj.build(ms, ds, u_prev, np.ones(8), np.zeros(8), P, c)
    assert -c[0] / P[0, 0] == pytest.approx(d / m, rel=1e-14)


def test_the_term_holds_saturated_wheels_and_leaves_light_ones() -> None:
    """Same problem, weight 0 -> 0.3: the saturated wheels' move from their previous force
    shrinks monotonically; a problem whose previous forces are all below the start gives
    the same allocation for every weight (the paper's objective, untouched)."""
    steer = np.array([0.05, 0.05, 0.0, 0.0])
    fz = np.array([3400.0, 2600.0, 3300.0, 2500.0])
    sat = np.repeat(fz, 2) * np.array([0.66, 0.67, 0.68, 0.65, -0.65, 0.69, -0.67, 0.67])
    M = effectiveness_matrix(steer, CAL.a_m, CAL.b_m, CAL.track_m)
    d = M @ sat + np.array([250.0, -200.0, 400.0])
    moves = []
    for weight in (0.0, 0.003, 0.03, 0.3):
        f = Allocator("jd", "box", _cal(weight)).solve(d, steer, fz, 1.0, sat).f
        moves.append(float(np.linalg.norm(f - sat)))
    assert all(b < a for a, b in itertools.pairwise(moves)), moves
    light = 0.5 * sat  # utilisation 0.47
    d = M @ light + np.array([250.0, -200.0, 400.0])
    ci = cruise_inputs(vx=22.0, steer=steer, fx_prev=light[0::2], fz=fz)
    f0 = Allocator("jd", "afv", _cal(0.0)).solve(d, steer, fz, 1.0, light, ci).f
    for weight in (0.003, 0.3):
        f = Allocator("jd", "afv", _cal(weight)).solve(d, steer, fz, 1.0, light, ci).f
        assert np.array_equal(f, f0)
