"""Workload on the null space of the effectiveness matrix (``objectives.null_term``).

Oracles: the compiled kernel against the numpy reference (projector from an SVD null basis,
the kernel inverts the 3 x 3 Gram matrix); the term is the projector's definition (zero on
M~'s row space, w on its null space); with the weight at zero the QP is today's; where no
constraint binds the J_z optimum lies in M~'s row space, so the term leaves the allocation
unchanged (closed form); with the term the allocation is the unique minimiser of an
independently built QP solved by a second solver (quadprog, active set).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import quadprog

from dbc.validate import InputError
from ecu.allocation._qp_kernel import add_null_term
from ecu.allocation.allocator import Allocator
from ecu.allocation.objectives import null_term
from ecu.calibration import Calibration

from .helpers import CAL, random_inputs


def _cal(weight: float) -> Calibration:
    return dataclasses.replace(CAL, alloc_null_weight=weight)


def _scaled_m(rng: np.random.Generator) -> tuple[Allocator, np.ndarray]:
    alloc = Allocator("jd", "afv", CAL)
    demand, steer, fz, mu, f_prev, ci = random_inputs(rng)
    alloc.solve(demand, steer, fz, mu, f_prev, ci)
    return alloc, alloc._ms.copy()


def test_kernel_equals_reference_and_is_the_projector() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        _, ms = _scaled_m(rng)
        w = float(rng.uniform(1e-6, 1e-1))
        Pk = np.zeros((8, 8), order="F")
        Pr = np.zeros((8, 8))
        add_null_term(ms, w, Pk)
        null_term(ms, w, Pr)
        np.testing.assert_allclose(Pk, Pr, atol=1e-12 * w, rtol=0)
        # zero on the row space, w on the null space (eigenvalues 2w x 5, 0 x 3)
        np.testing.assert_allclose(Pk @ ms.T, 0.0, atol=1e-12)
        ev = np.linalg.eigvalsh(0.5 * (Pk + Pk.T))
        np.testing.assert_allclose(ev, [0.0] * 3 + [2.0 * w] * 5, atol=1e-12)


def test_weight_zero_adds_nothing() -> None:
    rng = np.random.default_rng(4)
    _, ms = _scaled_m(rng)
    P = np.zeros((8, 8), order="F")
    add_null_term(ms, 0.0, P)
    null_term(ms, 0.0, P)
    assert not P.any()
    a0, a1 = Allocator("jd", "afv", CAL), Allocator("jd", "afv", _cal(0.0))
    for _ in range(20):
        args = random_inputs(rng)
        r0, r1 = a0.solve(*args), a1.solve(*args)
        assert np.array_equal(r0.f, r1.f)
        assert np.array_equal(a0._P, a1._P) and np.array_equal(a0._c, a1._c)


def test_unconstrained_jz_optimum_is_unchanged() -> None:
    """J_z without a binding constraint: u* = (M~'QM~ + rho I)^-1 M~'Q d~ lies in M~'s row
    space, where the term is zero, so with any weight the allocation is the same (both are
    the exact interior optimum)."""
    rng = np.random.default_rng(5)
    base = Allocator("jz", "box", CAL)
    heavy = Allocator("jz", "box", _cal(1e-2))
    n = 0
    for _ in range(40):
        demand, steer, fz, mu, f_prev, ci = random_inputs(rng)
        demand = 0.3 * demand
        r0 = base.solve(demand, steer, fz, mu, f_prev, ci)
        r1 = heavy.solve(demand, steer, fz, mu, f_prev, ci)
        if r0.iterations == 0 and r1.iterations == 0:
            n += 1
            np.testing.assert_allclose(r1.f, r0.f, atol=1e-6)
    assert n >= 20


@pytest.mark.parametrize("objective", ["jz", "jd"])
@pytest.mark.parametrize("constraint", ["box", "octagon", "afv"])
def test_allocation_is_the_second_solvers_minimiser(objective: str, constraint: str) -> None:
    """P built here from the allocator's M~ with an SVD null basis (not the kernel), solved
    by quadprog: with the term the QP is strictly convex with curvature >= 2 w on the null
    space, so piqp's answer, whose objective is within ~1e-9 of the minimum, must lie within
    sqrt(2e-9 / (2 w)) ~ 1.4e-3 scaled of the unique minimiser (2e-3 asserted); without the
    term the same objective gap allows ~2e-2 along those directions."""
    w = 1e-3
    rng = np.random.default_rng(6)
    alloc = Allocator(objective, constraint, _cal(w))
    for _ in range(15):
        demand, steer, fz, mu, f_prev, ci = random_inputs(rng)
        res = alloc.solve(demand, steer, fz, mu, f_prev, ci)
        assert res.fallback == "none"
        ms = alloc._ms
        P = alloc._P.copy()
        # remove the kernel's term and add the independent one
        Pk = np.zeros((8, 8), order="F")
        add_null_term(ms, w, Pk)
        P0 = P - Pk
        nb = np.linalg.svd(ms)[2][3:].T
        P1 = P0 + 2.0 * w * nb @ nb.T
        assert np.linalg.eigvalsh(0.5 * (P1 + P1.T)).min() >= 2.0 * w * (1 - 1e-9)
        x = quadprog.solve_qp(np.ascontiguousarray(0.5 * (P1 + P1.T)), -alloc._c,
                              -alloc._G.T.copy(), -alloc._h)[0]
        np.testing.assert_allclose(res.f / alloc._scale, x, atol=2e-3)


def test_calibration_key_default_and_range(tmp_path) -> None:
    """A calibration TOML without the key has the term off; a negative weight is refused."""
    from ecu.calibration import _HERE

    src = (_HERE / "default.toml").read_text()
    lines = [ln for ln in src.splitlines() if not ln.startswith("alloc_null_weight")]
    p = tmp_path / "old.toml"
    p.write_text("\n".join(lines) + "\n")
    assert Calibration.load(p).alloc_null_weight == 0.0
    body = "\n".join(lines).replace("[allocation]\n", "[allocation]\nalloc_null_weight = -1\n")
    p.write_text(body + "\n")
    with pytest.raises(InputError, match="alloc_null_weight"):
        Calibration.load(p)
    with pytest.raises(ValueError, match="alloc_null_weight"):
        Allocator("jd", "afv", _cal(-1.0))


def test_qp_tolerances_reach_piqp() -> None:
    """The calibration's piqp tolerances are the solver's settings; the defaults are the
    former hard-coded 1e-8 / 1e-9."""
    assert (CAL.alloc_qp_eps_abs, CAL.alloc_qp_eps_rel) == (1e-8, 1e-9)
    alloc = Allocator("jd", "afv", dataclasses.replace(CAL, alloc_qp_eps_abs=1e-11,
                                                       alloc_qp_eps_rel=1e-12))
    s = alloc.qp._solver.settings
    assert (s.eps_abs, s.eps_rel) == (1e-11, 1e-12)
