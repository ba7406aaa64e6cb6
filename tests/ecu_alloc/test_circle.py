"""Friction circle (eq. 25) as a QCQP by cutting planes, against an SOCP solver."""

from __future__ import annotations

import clarabel
import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy import sparse

from ecu.allocation import Allocator

from .helpers import CAL, random_inputs


def _socp(P: np.ndarray, c: np.ndarray) -> np.ndarray:
    """min 1/2 u'Pu + c'u s.t. |u_i| <= 1 per wheel, by Clarabel (interior-point SOCP)."""
    A = np.zeros((12, 8))
    b = np.zeros(12)
    for w in range(4):
        b[3 * w] = 1.0
        A[3 * w + 1, 2 * w] = -1.0
        A[3 * w + 2, 2 * w + 1] = -1.0
    s = clarabel.DefaultSettings()
    s.verbose = False
    solver = clarabel.DefaultSolver(sparse.csc_matrix(np.triu(P)), c, sparse.csc_matrix(A), b,
                                    [clarabel.SecondOrderConeT(3)] * 4, s)
    sol = solver.solve()
    # AlmostSolved: Clarabel's reduced-accuracy tolerances (1e-5 relative gap) are met, far
    # inside the 0.5 % / 2 % this oracle is compared at; seen on ill-conditioned draws
    assert str(sol.status) in ("Solved", "AlmostSolved")
    return np.array(sol.x)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), objective=st.sampled_from(["jz", "jd"]),
       boost=st.floats(0.5, 2.5))
# a weakly active wheel left 2 % inside the circle when refinement stopped at 1 + 0.002
@example(seed=277020, objective="jz", boost=1.25)
@example(seed=567599, objective="jd", boost=1.5263047181314087)
@example(seed=470286391, objective="jz", boost=1.3039377808068293)
def test_circle_matches_socp_and_lies_on_or_inside_the_circle(
    seed: int, objective: str, boost: float
) -> None:
    """Oracle: Clarabel's SOCP optimum of the same scaled problem: the cutting-plane answer
    lies within the circle (and within 0.5 % of it where the SOCP's is on it), its objective
    is within 0.5 % of the SOCP's, and M f within 2 % of mu m g of the SOCP's."""
    rng = np.random.default_rng(seed)
    alloc = Allocator(objective, "circle", CAL)
    demand, steer, fz, mu, f_prev, ci = random_inputs(rng)
    res = alloc.solve(demand * boost, steer, fz, mu, f_prev, ci)
    assert res.fallback == "none"
    u = res.f / alloc._scale
    r = np.hypot(u[0::2], u[1::2])
    assert np.all(r <= 1.0 + 1e-9)
    P, c = alloc._P, alloc._c
    x = _socp(P, c)
    rx = np.hypot(x[0::2], x[1::2])
    on = rx > 0.999
    assert np.all(r[on] >= 0.995)
    obj = lambda v: 0.5 * v @ P @ v + c @ v  # noqa: E731
    j0 = obj(np.zeros(8))  # offset: compare the objective decrease from u = 0
    assert abs((obj(u) - j0) - (obj(x) - j0)) <= 5e-3 * abs(obj(x) - j0) + 1e-9
    # the optimum is nearly flat along the circle (the adhesion weight is small), so compare
    # what the forces deliver, not where exactly they sit on the circle
    delivered = alloc.M @ (x * alloc._scale)
    assert np.all(np.abs(res.achieved - delivered) <= 0.02 * mu * CAL.demand_scale_n)


def test_refinement_is_bounded() -> None:
    """Oracle: the iteration bound by construction: at most 1 + max_cuts QP solves."""
    rng = np.random.default_rng(5)
    alloc = Allocator("jz", "circle", CAL)
    for _ in range(30):
        demand, steer, fz, mu, f_prev, ci = random_inputs(rng)
        res = alloc.solve(demand * 3, steer, fz, mu, f_prev, ci)
        assert 1 <= res.solves <= 1 + CAL.alloc_circle_max_cuts
        assert np.all(np.isfinite(res.f))
