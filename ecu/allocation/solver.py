"""The QP solver behind the allocation: piqp's DenseSolver, set up once, updated each cycle.

min 1/2 u'Pu + c'u  s.t.  G u <= h, with fixed dimensions (n = 8, m = 4 K rows) so that
``update`` (allocation-free in piqp) applies. Iterations are bounded by ``max_iter``; piqp
has no warm start (NOTES section 5). The caller decides what to do with a non-solved status.

Before piqp, the exact interior optimum is tried (:mod:`._interior_kernel`): when the
unconstrained minimiser satisfies every row it is the QP's unique optimum, returned as
solved in 0 iterations; otherwise piqp solves the problem as given.
"""

from __future__ import annotations

import numpy as np
import piqp

from ._interior_kernel import interior_optimum

SOLVED = int(piqp.Status.PIQP_SOLVED)


class PiqpSolver:
    """Thin stateful wrapper: first call sets up, later calls update the same problem."""

    def __init__(self, n: int, m: int, max_iter: int = 50, eps_abs: float = 1e-8,
                 eps_rel: float = 1e-9, exact_interior: bool = True) -> None:
        self.n = n
        self.m = m
        self._solver = piqp.DenseSolver()
        self._solver.settings.max_iter = int(max_iter)
        self._solver.settings.eps_abs = float(eps_abs)
        self._solver.settings.eps_rel = float(eps_rel)
        self._ready = False
        self.exact_interior = exact_interior
        self.interior = False  # the last solve was the exact interior optimum (no piqp)
        self.chol = np.zeros((n, n))  # work space of the interior check's Cholesky factor
        self.x = np.zeros(n)

    def solve(self, P: np.ndarray, c: np.ndarray, G: np.ndarray, h: np.ndarray) -> tuple[int, int]:
        """Solve; returns (status, iterations). The iterate is in ``self.x`` (a copy)."""
        if self.exact_interior and interior_optimum(P, c, G, h, self.chol, self.x):
            return self.interior_solved()
        return self.solve_piqp(P, c, G, h)

    def interior_solved(self) -> tuple[int, int]:
        """Record that ``self.x`` holds the exact interior optimum (found by the caller with
        ``interior_optimum(P, c, G, h, self.chol, self.x)``): solved, 0 iterations."""
        self.interior = True
        return SOLVED, 0

    def solve_piqp(self, P: np.ndarray, c: np.ndarray, G: np.ndarray,
                   h: np.ndarray) -> tuple[int, int]:
        """piqp alone (no interior check); returns (status, iterations), iterate in ``self.x``."""
        self.interior = False
        s = self._solver
        if self._ready:
            s.update(P, c, None, None, G, None, h)  # (P, c, A, b, G, h_l, h_u)
        else:
            s.setup(P, c, None, None, G, None, h)
            self._ready = True
        status = int(s.solve())
        res = s.result
        self.x[:] = res.x
        return status, int(res.info.iter)
