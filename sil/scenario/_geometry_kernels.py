"""Compiled path projection: the fine search and the along-track follow-up of
:func:`sil.scenario.geometry.project_to_path`.

The same operations in the same order as the numpy reference in ``geometry``
(``_project_block_reference``, ``_follow_along_reference``): the candidate
segments visited in the reference's flattened order and the first minimum kept,
as ``np.argmin`` does, so the results are bit-identical (tested equal). No
temporary arrays of (points x candidates x window): memory is the output only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _clip01(v: float) -> float:
    """``np.clip(v, 0.0, 1.0)`` for a finite v."""
    if v < 0.0:
        return 0.0
    if v > 1.0:
        return 1.0
    return v


@njit(cache=True)
def project_fine(px: np.ndarray, py: np.ndarray, ps: np.ndarray, cand: np.ndarray,
                 stride: int, xf: np.ndarray, yf: np.ndarray,
                 s_out: np.ndarray, e_out: np.ndarray) -> None:
    """Nearest point on the segments within two strides of each point's candidate
    vertices ``cand`` (n, n_cand): station into ``s_out``, signed error into ``e_out``."""
    m = px.size
    n, n_cand = cand.shape
    for i in range(n):
        x = xf[i]
        y = yf[i]
        best = np.inf
        bseg = -1
        bt = 0.0
        bcross = 0.0
        for c in range(n_cand):
            jc = cand[i, c]
            for o in range(-2 * stride, 2 * stride + 1):
                sg = jc + o
                if sg < 0:
                    sg = 0
                elif sg > m - 2:
                    sg = m - 2
                ax = px[sg]
                ay = py[sg]
                dx = px[sg + 1] - ax
                dy = py[sg + 1] - ay
                len2 = dx * dx + dy * dy
                qx = x - ax
                qy = y - ay
                t = _clip01((qx * dx + qy * dy) / (len2 if len2 > 0 else 1.0))
                rx = qx - t * dx
                ry = qy - t * dy
                d2 = rx * rx + ry * ry
                if d2 < best or bseg < 0:
                    best = d2
                    bseg = sg
                    bt = t
                    bcross = dx * qy - dy * qx
        dist = math.sqrt(best)
        s_out[i] = ps[bseg] + bt * (ps[bseg + 1] - ps[bseg])
        e_out[i] = -dist if bcross < 0.0 else dist


@njit(cache=True)
def follow_along(px: np.ndarray, py: np.ndarray, ps: np.ndarray, x: np.ndarray,
                 y: np.ndarray, s_out: np.ndarray, e_out: np.ndarray, jump_m: float,
                 window_m: float, tol_m: float) -> None:
    """Replace station jumps of a time-ordered trace by the projection near the previous
    station (in place); see ``geometry._follow_along_reference``."""
    prev = math.nan
    for i in range(x.size):
        if not math.isfinite(s_out[i]):
            continue
        if math.isfinite(prev) and abs(s_out[i] - prev) > jump_m:
            lo = max(int(np.searchsorted(ps, prev - window_m)) - 1, 0)
            hi = min(int(np.searchsorted(ps, prev + window_m)) + 1, ps.size - 1)
            if hi > lo:
                best = np.inf
                bk = -1
                bt = 0.0
                bcross = 0.0
                for j in range(lo, hi):
                    ax = px[j]
                    ay = py[j]
                    dx = px[j + 1] - ax
                    dy = py[j + 1] - ay
                    len2 = dx * dx + dy * dy
                    qx = x[i] - ax
                    qy = y[i] - ay
                    t = _clip01((qx * dx + qy * dy) / (len2 if len2 > 0 else 1.0))
                    ux = qx - t * dx
                    uy = qy - t * dy
                    d2 = ux * ux + uy * uy
                    if d2 < best or bk < 0:
                        best = d2
                        bk = j
                        bt = t
                        bcross = dx * qy - dy * qx
                dist = math.sqrt(best)
                if dist <= abs(e_out[i]) + tol_m:
                    s_out[i] = ps[bk] + bt * (ps[bk + 1] - ps[bk])
                    e_out[i] = -dist if bcross < 0.0 else dist
        prev = s_out[i]
