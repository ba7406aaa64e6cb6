"""The QP's interior optimum, exact and compiled: the unconstrained minimiser when it is feasible.

For min 1/2 u'Pu + c'u s.t. G u <= h with P positive definite, the unconstrained minimiser
u* = -P^-1 c is the constrained optimum whenever G u* <= h holds: it satisfies the KKT
conditions with every multiplier zero (stationarity P u* + c = 0, primal feasibility, and
complementarity trivially), and a strictly convex QP has exactly one KKT point. So when no
constraint is active at the optimum (most periods of a gentle manoeuvre), one 8 x 8
Cholesky solve and a pass over the rows give the exact answer that piqp, an interior-point
method, approaches to its tolerance; any other case goes to piqp unchanged.

:func:`interior_optimum_reference` is the readable numpy form (the kernel's oracle).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def interior_optimum(P: np.ndarray, c: np.ndarray, G: np.ndarray, h: np.ndarray,
                     L: np.ndarray, x: np.ndarray) -> bool:
    """Write -P^-1 c into x and return True if it satisfies every row of G x <= h.

    False (x then unspecified) when P is not numerically positive definite (a Cholesky
    pivot <= 0 or not finite) or some row is violated or not finite. L (n, n) is work
    space for the Cholesky factor."""
    n = P.shape[0]
    for j in range(n):
        s = P[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0 or not math.isfinite(s):  # also catches NaN
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = P[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    # forward L y = -c, then back L' x = y
    for i in range(n):
        t = -c[i]
        for k in range(i):
            t -= L[i, k] * x[k]
        x[i] = t / L[i, i]
    for i in range(n - 1, -1, -1):
        t = x[i]
        for k in range(i + 1, n):
            t -= L[k, i] * x[k]
        x[i] = t / L[i, i]
    for r in range(G.shape[0]):
        g = -h[r]
        for j in range(n):
            g += G[r, j] * x[j]
        if not g <= 0.0:  # also catches NaN
            return False
    return True


def interior_optimum_reference(P: np.ndarray, c: np.ndarray, G: np.ndarray,
                               h: np.ndarray) -> np.ndarray | None:
    """-P^-1 c if P is positive definite and the point satisfies G x <= h, else None."""
    try:
        L = np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return None
    x = np.linalg.solve(L.T, np.linalg.solve(L, -c))
    r = G @ x - h
    return x if bool(np.all(r <= 0.0)) else None
