"""The exact interior optimum tried before piqp.

Oracles: numpy's Cholesky solve and row check (``interior_optimum_reference``) for the
kernel; quadprog (Goldfarb-Idnani active set, an independent exact solver) and piqp at
tight tolerances for the claim that a feasible unconstrained minimiser is the constrained
optimum; the KKT conditions; exact row boundaries.
"""

from __future__ import annotations

import numpy as np
import piqp
import pytest
import quadprog
from hypothesis import given, settings
from hypothesis import strategies as st

from ecu.allocation import Allocator
from ecu.allocation._interior_kernel import interior_optimum, interior_optimum_reference
from ecu.allocation.solver import SOLVED, PiqpSolver

from .helpers import CAL, cruise_inputs, random_inputs


def _allocation_qp(seed: int, demand_gain: float) -> tuple[np.ndarray, ...]:
    """P, c, G, h of the default allocator (J_d, AFV) on a random problem: a random
    realistic one (``random_inputs``), or with ``demand_gain`` < 0.5 a car cruising
    with small random demands (where no row is active at the optimum)."""
    rng = np.random.default_rng(seed)
    alloc = Allocator("jd", "afv", CAL)
    if demand_gain >= 0.5:
        demand, steer, fz, mu, f_prev, ci = random_inputs(rng)
        alloc.solve(demand * demand_gain, steer, fz, mu, f_prev, ci)
    else:
        demand = rng.uniform(-1.0, 1.0, 3) * demand_gain * CAL.demand_scale_n
        ci = cruise_inputs(vx=float(rng.uniform(5.0, 30.0)))
        alloc.solve(demand, np.zeros(4), CAL.static_fz_n, 1.0, np.zeros(8), ci)
    return alloc._P.copy(), alloc._c.copy(), alloc._G.copy(), alloc._h.copy()


def _kernel(P, c, G, h) -> np.ndarray | None:
    x = np.zeros(P.shape[0])
    ok = interior_optimum(P, c, G, h, np.zeros_like(P), x)
    return x if ok else None


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), gain=st.sampled_from([0.01, 0.05, 0.3, 1.0]))
def test_kernel_equals_the_numpy_reference(seed: int, gain: float) -> None:
    P, c, G, h = _allocation_qp(seed, gain)
    got, want = _kernel(P, c, G, h), interior_optimum_reference(P, c, G, h)
    assert (got is None) == (want is None)
    if want is not None:
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


def test_a_feasible_interior_point_is_the_constrained_optimum() -> None:
    """KKT with zero multipliers, and the optimum of quadprog and of piqp run to 1e-12."""
    tight = piqp.DenseSolver()
    tight.settings.eps_abs = 1e-12
    tight.settings.eps_rel = 1e-14
    tight.settings.eps_duality_gap_abs = 1e-14
    tight.settings.eps_duality_gap_rel = 1e-14
    found = 0
    for seed in range(60):
        P, c, G, h = _allocation_qp(seed, 0.05)
        x = _kernel(P, c, G, h)
        if x is None:
            continue
        found += 1
        np.testing.assert_allclose(P @ x + c, 0.0, atol=1e-12)
        assert np.all(G @ x <= h)
        qp = quadprog.solve_qp(np.ascontiguousarray(P), -c, -G.T.copy(), -h)[0]
        np.testing.assert_allclose(x, qp, atol=1e-7)
        tight.setup(P, c, None, None, G, None, h)
        assert tight.solve() == piqp.Status.PIQP_SOLVED
        np.testing.assert_allclose(x, tight.result.x, atol=1e-6)
    assert found >= 20  # small demands: the interior case must actually be exercised


def test_row_boundary_is_exact() -> None:
    """A row met with equality holds; the same row one ulp tighter is a violation."""
    P = np.diag([4.0, 16.0])  # Cholesky factor diag(2, 4): exact in binary
    c = np.array([-2.0, -4.0])  # minimiser (0.5, 0.25)
    G = np.array([[1.0, 0.0], [0.0, 1.0]])
    x = _kernel(P, c, G, np.array([0.5, 0.25]))
    np.testing.assert_array_equal(x, [0.5, 0.25])
    assert _kernel(P, c, G, np.array([np.nextafter(0.5, 0.0), 1.0])) is None
    assert _kernel(P, c, G, np.array([1.0, np.nextafter(0.25, 0.0)])) is None


@pytest.mark.parametrize("P", [np.diag([1.0, -1.0]), np.diag([1.0, 0.0]),
                               np.diag([1.0, np.nan]), np.diag([np.inf, 1.0])])
def test_not_positive_definite_goes_to_piqp(P: np.ndarray) -> None:
    G, h = np.eye(2), np.ones(2)
    c = np.zeros(2)
    assert _kernel(P, c, G, h) is None
    assert interior_optimum_reference(P, c, G, h) is None or not np.isfinite(P).all()


def test_non_finite_rows_are_not_feasible() -> None:
    P, c = np.eye(2), np.zeros(2)
    assert _kernel(P, c, np.array([[np.nan, 0.0]]), np.ones(1)) is None
    assert _kernel(P, c, np.eye(2), np.array([1.0, np.nan])) is None


def test_solver_uses_piqp_only_when_a_row_is_active() -> None:
    """The interior case: solved in 0 iterations, piqp untouched; an active row: piqp's
    iterations and its optimum (equal to quadprog's objective)."""
    s = PiqpSolver(2, 2)
    P, c = np.diag([2.0, 4.0]), np.array([-1.0, -1.0])
    assert s.solve(P, c, np.eye(2), np.ones(2)) == (SOLVED, 0)
    assert s.interior
    np.testing.assert_allclose(s.x, [0.5, 0.25])
    status, it = s.solve(P, c, np.eye(2), np.array([0.1, 1.0]))
    assert status == SOLVED and it > 0 and not s.interior
    np.testing.assert_allclose(s.x, [0.1, 0.25], atol=1e-6)


def test_allocator_at_cruise_takes_the_interior_optimum() -> None:
    alloc = Allocator("jd", "afv", CAL)
    res = alloc.solve(np.array([200.0, 0.0, 0.0]), np.zeros(4), CAL.static_fz_n, 1.0,
                      np.zeros(8), cruise_inputs())
    assert (res.status, res.iterations, res.fallback) == (1, 0, "none")
    assert alloc.qp.interior
    np.testing.assert_allclose(res.achieved, [200.0, 0.0, 0.0], atol=1.0)
