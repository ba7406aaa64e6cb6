"""Course geometry shared by maneuvers and metrics: path projection, body, gates, cones."""

from __future__ import annotations

import math
from collections.abc import Sequence
from types import ModuleType

import numpy as np

from ecu.reference import PathReference

Lane = tuple[float, float, float, float]
"""A gated section: (x_start, x_end, y_low, y_high) [m]."""

# ---------------------------------------------------------------------------
# path geometry


_COARSE_CANDIDATES = 4


def project_to_path(
    path: PathReference, x_m: np.ndarray, y_m: np.ndarray, along: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Project points onto the reference polyline: (station s [m], signed lateral error [m]).

    The error is the Euclidean distance to the nearest point of the polyline
    (segments between consecutive samples, ends clamped), signed by the side:
    positive when the point is left of the local segment direction. Coarse-to-fine
    search: the four nearest vertices among about 256 evenly spaced ones, then an
    exact search over the segments within two coarse strides of each, which is exact
    for paths whose curvature radius exceeds the coarse spacing, also where the path
    passes near itself.

    ``along=True`` treats the points as a car's trace in time order: where the nearest
    point jumps in station (a path that passes over itself: a circle's later laps lie on
    its first, its entry meets the lead-in), the point is projected onto the stretch of
    path around the previous point's station instead, if that stretch is within
    ``_ALONG_TOL_M`` of the nearest distance. Paths that never come near themselves give
    the same result either way.

    The fine search and the along-track pass run as compiled kernels
    (``sil.scenario._geometry_kernels``); :func:`project_to_path_reference` is the
    readable numpy form they are tested bit-identical to. A small search (a short
    run's trace) takes the numpy form: it finishes before the kernels would have loaded.
    """
    n = int(np.size(x_m))
    m = path.x_m.size
    fine = n * _COARSE_CANDIDATES * (4 * _stride(path) + 1) + n * (m // max(_stride(path), 1))
    return _project(path, x_m, y_m, along, compiled=fine >= _COMPILED_MIN_ELEMENTS)


def project_to_path_reference(
    path: PathReference, x_m: np.ndarray, y_m: np.ndarray, along: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """The numpy reference of :func:`project_to_path` (same results, to the bit)."""
    return _project(path, x_m, y_m, along, compiled=False)


def _project(path: PathReference, x_m: np.ndarray, y_m: np.ndarray, along: bool,
             compiled: bool) -> tuple[np.ndarray, np.ndarray]:
    x = np.atleast_1d(np.asarray(x_m, dtype=float))
    y = np.atleast_1d(np.asarray(y_m, dtype=float))
    px, py, ps = path.x_m, path.y_m, path.s_m
    m = px.size
    stride = _stride(path)
    coarse = np.unique(np.append(np.arange(0, m, stride), m - 1))
    s_out = np.full(x.shape, math.nan)
    e_out = np.full(x.shape, math.nan)
    finite = np.isfinite(x) & np.isfinite(y)
    xf_all, yf_all = x[finite], y[finite]
    if xf_all.size == 0:
        return s_out, e_out
    # points go in blocks that bound the memory: the reference's fine search holds
    # (points x candidates x 4 strides) values per array, and the stride grows with the
    # path's length (a 10 min circle would otherwise need tens of GB); the compiled
    # search holds only the coarse distances (points x coarse vertices)
    n_cand = min(_COARSE_CANDIDATES, coarse.size)
    fine = 0 if compiled else n_cand * (4 * stride + 1)
    block = max(1, _BLOCK_ELEMENTS // (fine + coarse.size))
    s_fin = np.empty(xf_all.size)
    e_fin = np.empty(xf_all.size)
    pxc, pyc = px[coarse], py[coarse]
    for lo in range(0, xf_all.size, block):
        hi = min(lo + block, xf_all.size)
        xf, yf = xf_all[lo:hi], yf_all[lo:hi]
        cand = _candidates(pxc, pyc, coarse, n_cand, xf, yf)
        if compiled:
            _kernels().project_fine(px, py, ps, cand, stride, xf, yf, s_fin[lo:hi],
                                    e_fin[lo:hi])
        else:
            s_fin[lo:hi], e_fin[lo:hi] = _project_block_reference(
                px, py, ps, cand, stride, xf, yf)
    s_out[finite] = s_fin
    e_out[finite] = e_fin
    if along:
        if compiled:
            _kernels().follow_along(px, py, ps, x, y, s_out, e_out, _ALONG_JUMP_M,
                                    _ALONG_WINDOW_M, _ALONG_TOL_M)
        else:
            _follow_along_reference(path, x, y, s_out, e_out)
    return s_out, e_out


def _stride(path: PathReference) -> int:
    """Vertex stride of the coarse search: about 256 coarse vertices, but never farther
    apart than _COARSE_SPACING_M. On a long path (a 10 min circle's laps) a wider spacing
    exceeds the curvature radius the search is exact for, and the first points found a
    lap several metres away."""
    ps = path.s_m
    m = ps.size
    ds = (ps[-1] - ps[0]) / max(m - 1, 1)
    cap = max(1, int(_COARSE_SPACING_M / ds)) if ds > 0 else m
    return max(1, min(m // 256, cap))


# values of the search (fine segments plus coarse distances) from which the compiled
# kernels beat the numpy form including their load from numba's cache (about 0.3 s)
_COMPILED_MIN_ELEMENTS = 2_000_000


def _kernels() -> ModuleType:
    """The compiled kernels, imported on first use (numba stays off the import path)."""
    from sil.scenario import _geometry_kernels

    return _geometry_kernels


def _candidates(pxc: np.ndarray, pyc: np.ndarray, coarse: np.ndarray, n_cand: int,
                xf: np.ndarray, yf: np.ndarray) -> np.ndarray:
    """The ``n_cand`` nearest coarse vertices of each point, (n, n_cand) path indices.

    The few nearest, not only the nearest: on a path that passes near itself (a
    circle's laps, its entry) the nearest coarse vertex can lie on the wrong part while
    the true nearest point sits between two coarse vertices of another."""
    d2c = (xf[:, None] - pxc) ** 2 + (yf[:, None] - pyc) ** 2
    nearest = np.argpartition(d2c, n_cand - 1, axis=1)[:, :n_cand]
    return coarse[nearest]


_COARSE_SPACING_M = 5.0  # the widest spacing of the coarse search's vertices
_BLOCK_ELEMENTS = 1 << 21  # values per array of one block's fine search (16 MB of floats)


def _project_block_reference(px: np.ndarray, py: np.ndarray, ps: np.ndarray,
                             j: np.ndarray, stride: int, xf: np.ndarray, yf: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Station and signed error of finite points ``xf, yf`` from their candidate
    vertices ``j`` (n, n_cand): every segment within two strides of each, the nearest
    (the first of equals, in candidate then segment order)."""
    m = px.size
    offsets = np.arange(-2 * stride, 2 * stride + 1)
    seg = np.clip(j[:, :, None] + offsets, 0, m - 2).reshape(xf.size, -1)
    ax, ay = px[seg], py[seg]
    bx, by = px[seg + 1], py[seg + 1]
    dx, dy = bx - ax, by - ay
    len2 = dx * dx + dy * dy
    qx, qy = xf[:, None] - ax, yf[:, None] - ay
    t = np.clip((qx * dx + qy * dy) / np.where(len2 > 0, len2, 1.0), 0.0, 1.0)
    rx, ry = qx - t * dx, qy - t * dy
    d2 = rx * rx + ry * ry
    k = np.argmin(d2, axis=1)
    rows = np.arange(xf.size)
    best_seg = seg[rows, k]
    tb = t[rows, k]
    cross = dx[rows, k] * qy[rows, k] - dy[rows, k] * qx[rows, k]
    dist = np.sqrt(d2[rows, k])
    s = ps[best_seg] + tb * (ps[best_seg + 1] - ps[best_seg])
    return s, np.where(cross < 0.0, -dist, dist)


_ALONG_JUMP_M = 5.0  # a station step larger than this between two samples is a jump
_ALONG_WINDOW_M = 10.0  # the stretch searched around the previous station, each way
_ALONG_TOL_M = 0.5  # accept the stretch's point if at most this much farther than the nearest


def _follow_along_reference(path: PathReference, x: np.ndarray, y: np.ndarray, s_out: np.ndarray,
                  e_out: np.ndarray) -> None:
    """Replace station jumps of a time-ordered trace by the projection near the previous
    station (in place); see :func:`project_to_path`."""
    px, py, ps = path.x_m, path.y_m, path.s_m
    prev = math.nan
    for i in range(x.size):
        if not math.isfinite(s_out[i]):
            continue
        if math.isfinite(prev) and abs(s_out[i] - prev) > _ALONG_JUMP_M:
            lo = int(np.searchsorted(ps, prev - _ALONG_WINDOW_M))
            hi = int(np.searchsorted(ps, prev + _ALONG_WINDOW_M))
            lo, hi = max(lo - 1, 0), min(hi + 1, ps.size - 1)
            if hi > lo:
                ax, ay = px[lo:hi], py[lo:hi]
                dx, dy = px[lo + 1:hi + 1] - ax, py[lo + 1:hi + 1] - ay
                len2 = dx * dx + dy * dy
                qx, qy = x[i] - ax, y[i] - ay
                t = np.clip((qx * dx + qy * dy) / np.where(len2 > 0, len2, 1.0), 0.0, 1.0)
                d2 = (qx - t * dx) ** 2 + (qy - t * dy) ** 2
                k = int(np.argmin(d2))
                dist = math.sqrt(float(d2[k]))
                if dist <= abs(e_out[i]) + _ALONG_TOL_M:
                    j = lo + k
                    s_out[i] = ps[j] + float(t[k]) * (ps[j + 1] - ps[j])
                    cross = float(dx[k] * qy[k] - dy[k] * qx[k])
                    e_out[i] = -dist if cross < 0.0 else dist
        prev = s_out[i]


def lateral_error(path: PathReference, x_m: np.ndarray, y_m: np.ndarray,
                  along: bool = False) -> np.ndarray:
    """Signed lateral error [m] of points against a path (left positive); see project_to_path."""
    return project_to_path(path, x_m, y_m, along)[1]


def max_abs(values: np.ndarray) -> float:
    """max |v| over the finite values (NaN when there are none)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.max(np.abs(v))) if v.size else math.nan


def mean_abs(values: np.ndarray) -> float:
    """mean |v| over the finite values (NaN when there are none)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.mean(np.abs(v))) if v.size else math.nan


# ---------------------------------------------------------------------------
# body footprint, cones and gates


def body_corners(
    x_m: np.ndarray, y_m: np.ndarray, yaw_rad: np.ndarray, front_m: float, rear_m: float,
    width_m: float,
) -> np.ndarray:
    """Corners of the body rectangle, (N, 4, 2): front-left, front-right, rear-right, rear-left.

    The rectangle spans ``front_m`` ahead of and ``rear_m`` behind the CG
    along the heading, and ``width_m`` across it, centred on the CG laterally.
    """
    x = np.atleast_1d(np.asarray(x_m, dtype=float))
    y = np.atleast_1d(np.asarray(y_m, dtype=float))
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    lx = np.array([front_m, front_m, -rear_m, -rear_m])
    ly = np.array([width_m, -width_m, -width_m, width_m]) / 2.0
    cx = x[:, None] + np.atleast_1d(c)[:, None] * lx - np.atleast_1d(s)[:, None] * ly
    cy = y[:, None] + np.atleast_1d(s)[:, None] * lx + np.atleast_1d(c)[:, None] * ly
    return np.stack([cx, cy], axis=-1)


def lane_excursion(
    x_m: np.ndarray, y_m: np.ndarray, yaw_rad: np.ndarray, lanes: Sequence[Lane],
    front_m: float, rear_m: float, width_m: float,
) -> np.ndarray:
    """Per sample, how far [m] the body pokes out of the gates it overlaps (<= 0: inside).

    For each gate (x_start, x_end, y_low, y_high), the part of the body
    rectangle inside the strip x_start <= x <= x_end is taken exactly (its
    vertices are the rectangle corners in the strip and the crossings of the
    rectangle edges with the strip's two lines); the excursion is
    max(y_max - y_high, y_low - y_min) over that part. The result is the
    maximum over gates, or -inf where the body overlaps no gate.
    """
    corners = body_corners(x_m, y_m, yaw_rad, front_m, rear_m, width_m)
    cx, cy = corners[..., 0], corners[..., 1]
    nx, ny = np.roll(cx, -1, axis=1), np.roll(cy, -1, axis=1)
    out = np.full(cx.shape[0], -np.inf)
    for x0, x1, ylo, yhi in lanes:
        cand_y = [np.where((cx >= x0) & (cx <= x1), cy, np.nan)]
        for xl in (x0, x1):
            dx = nx - cx
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (xl - cx) / dx
            hit = (dx != 0) & (t >= 0.0) & (t <= 1.0)
            cand_y.append(np.where(hit, cy + t * (ny - cy), np.nan))
        ys = np.concatenate(cand_y, axis=1)
        has = np.any(np.isfinite(ys), axis=1)
        if not np.any(has):
            continue
        ymax = np.nanmax(np.where(has[:, None], ys, 0.0), axis=1)
        ymin = np.nanmin(np.where(has[:, None], ys, 0.0), axis=1)
        exc = np.where(has, np.maximum(ymax - yhi, ylo - ymin), -np.inf)
        out = np.maximum(out, exc)
    return out


def cones_struck(
    x_m: np.ndarray, y_m: np.ndarray, yaw_rad: np.ndarray, cones: np.ndarray,
    front_m: float, rear_m: float, width_m: float, cone_radius_m: float = 0.0,
) -> np.ndarray:
    """Indices of the cones the body touches at any sample.

    A cone is struck when the distance from its centre to the body rectangle
    (see body_corners) is at most ``cone_radius_m`` at some sample; with the
    default radius 0 that is "the cone position lies inside or on the body".
    """
    cones = np.asarray(cones, dtype=float).reshape(-1, 2)
    if cones.shape[0] == 0:
        return np.zeros(0, dtype=int)
    x = np.atleast_1d(np.asarray(x_m, dtype=float))
    y = np.atleast_1d(np.asarray(y_m, dtype=float))
    yaw = np.atleast_1d(np.asarray(yaw_rad, dtype=float))
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(yaw)
    x, y, yaw = x[ok], y[ok], yaw[ok]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    dx = cones[None, :, 0] - x[:, None]
    dy = cones[None, :, 1] - y[:, None]
    xb = c * dx + s * dy
    yb = -s * dx + c * dy
    out_x = np.maximum(np.maximum(-rear_m - xb, xb - front_m), 0.0)
    out_y = np.maximum(np.abs(yb) - width_m / 2.0, 0.0)
    touched = np.hypot(out_x, out_y) <= cone_radius_m
    return np.flatnonzero(np.any(touched, axis=0))
