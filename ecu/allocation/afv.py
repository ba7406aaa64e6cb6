"""Attainable force volume (AFV), eqs. (27)-(36) and Table II, rebuilt every cycle.

Per wheel, from the current torque and steering state:
  1. torque window of the next period, eqs. (27)-(29): magnitude and rate limits;
  2. slip-ratio window, eqs. (30)-(31): the wheel dynamics eq. (4) over one period with the
     current tire force estimate, omega' = omega + dT (T - fx r) / I_w, at constant vehicle
     speed; kappa = (omega' r - vx_w) / max(|vx_w|, v_min), vx_w the wheel-frame longitudinal
     speed of the wheel centre; clipped to [alloc_afv_kappa_min, alloc_afv_kappa_max];
  3. steering window, eqs. (32)-(34), and slip-angle window, eqs. (35)-(36):
     alpha = atan2(vy + x_i r, max(vx - y_i r, v_min)) - delta;
  4. Table II's eight vertices A1..A8 in (kappa, alpha); a corner whose combined slip is
     past full sliding (gamma_t > 3 mu Fz) moves along its kappa edge to the closed-form
     kappa_new where gamma_t = 3 mu Fz (the root nearest to the corner inside the window; the
     corner is kept when no root lies in the window: the whole edge slides);
  5. 16 more slip points on the window's boundary, four on each of its four edges, spread
     evenly along the edge's image in force space rather than in slip: each edge is
     pre-sampled at ``EDGE_PRESAMPLES`` + 1 equally spaced slip points, the brush forces form
     a polyline, and the four points split the measure "arc length / total arc length +
     turning angle / total turning angle" of that polyline into five equal parts (linear
     interpolation in the edge parameter, then the exact brush force there). Long sliding
     arcs and the sharp bend where an edge crosses the saturation boundary get the samples
     instead of the straight stretches (spacing in kappa left ~11 % of the area uncovered on
     wide windows); also used when the window collapses to a segment (where Table II's
     vertices coincide);
  6. the brush model (eq. 10) maps the 24 slip points to forces; the convex hull of the
     forces (monotone chain; near-duplicates merged and collinear points dropped, both by
     relative tolerances) is the polygon of Fig. 7, turned into half-planes n . u <= h in
     scaled coordinates u = f / (mu Fz_hat).
Degenerate windows (a point or a segment, e.g. a wheel at the torque limit with a tiny kappa
window, or all vertices collapsed by saturation) become a rectangle of half-width
``alloc_afv_inflate`` (scaled units) around the segment or point. Categories (b)-(d) of Fig. 6
are non-convex; like the paper, the convex hull of their vertices is used.
"""

from __future__ import annotations

import math

import numpy as np

from ecu.calibration import Calibration

from ..tire import KAPPA_FLOOR, brush_forces
from ._afv_kernel import afv_kernel_guarded
from ._qp_kernel import scale_vertices
from .afv_constants import (
    AREA_MIN,
    EDGE_FRACTIONS,
    EDGE_PRESAMPLES,
    LEN_MIN,
    MERGE_REL,
    N_POINTS,
    TURN_MIN,
    TURN_REL,
)
from .constraints import ConstraintInputs, ConstraintSet


def _finite(x: object, n: int = 4) -> np.ndarray:
    """float64 array of shape (n,), non-finite entries replaced by 0 (no copy if clean)."""
    a = np.asarray(x, dtype=np.float64).reshape(n)
    # a finite sum proves every entry finite (NaN/inf propagate); else the exact test
    if not math.isfinite(sum(a.tolist())) and not np.isfinite(a).all():
        a = np.where(np.isfinite(a), a, 0.0)
    return a if a.flags.c_contiguous else np.ascontiguousarray(a)


_F64 = np.dtype(np.float64)


def _c4(x: object) -> np.ndarray:
    """x as a contiguous float64 (4,) array (x itself when it already is one)."""
    if type(x) is np.ndarray and x.dtype == _F64 and x.shape == (4,) and x.strides == (8,):
        return x
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(4))


def _finite_scalar(x: float, default: float = 0.0) -> float:
    x = float(x)
    return x if math.isfinite(x) else default


def edge_sample_params(ux: np.ndarray, uy: np.ndarray) -> list[float]:
    """Edge parameters t in [0, 1] of the four edge samples, from the force polyline.

    ux, uy: the scaled brush forces at t_j = j / EDGE_PRESAMPLES, j = 0..EDGE_PRESAMPLES. The
    measure of segment j is len_j / sum(len) + turn_j / sum(turn), turn_j being half the
    turning angles at its two ends; the samples split the total measure at 1/5..4/5.
    (Plain Python, in the same order of operations as the compiled kernel.)
    """
    m = EDGE_PRESAMPLES
    seg_len = [0.0] * m
    seg_dx = [0.0] * m
    seg_dy = [0.0] * m
    total_len = 0.0
    for j in range(m):
        dx = float(ux[j + 1] - ux[j])
        dy = float(uy[j + 1] - uy[j])
        seg_dx[j], seg_dy[j] = dx, dy
        seg_len[j] = math.sqrt(dx * dx + dy * dy)
        total_len += seg_len[j]
    if total_len < LEN_MIN:
        return list(EDGE_FRACTIONS)
    turn = [0.0] * m
    total_turn = 0.0
    for j in range(m - 1):
        if seg_len[j] * seg_len[j + 1] > LEN_MIN * LEN_MIN:
            cr = seg_dx[j] * seg_dy[j + 1] - seg_dy[j] * seg_dx[j + 1]
            dt = seg_dx[j] * seg_dx[j + 1] + seg_dy[j] * seg_dy[j + 1]
            a = abs(math.atan2(cr, dt))
            turn[j] += 0.5 * a
            turn[j + 1] += 0.5 * a
            total_turn += a
    use_turn = total_turn > TURN_MIN
    meas = [0.0] * m
    total = 0.0
    for j in range(m):
        meas[j] = seg_len[j] / total_len
        if use_turn:
            meas[j] += turn[j] / total_turn
        total += meas[j]
    out = []
    j = 0
    cum = 0.0
    for frac in EDGE_FRACTIONS:
        target = frac * total
        while j < m - 1 and cum + meas[j] < target:
            cum += meas[j]
            j += 1
        r = (target - cum) / meas[j] if meas[j] > 0.0 else 0.0
        r = min(max(r, 0.0), 1.0)
        out.append((j + r) / m)
    return out


def merge_near_duplicates(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Drop every point within MERGE_REL x extent (max-norm) of an earlier kept point.

    extent = max(x range, y range) of all points; the first of a cluster is kept (a real
    brush force), so the hull's vertices stay attainable forces.
    """
    if not points:
        return []
    xmin = xmax = points[0][0]
    ymin = ymax = points[0][1]
    for x, y in points:
        xmin, xmax = min(xmin, x), max(xmax, x)
        ymin, ymax = min(ymin, y), max(ymax, y)
    tol = MERGE_REL * max(xmax - xmin, ymax - ymin)
    kept: list[tuple[float, float]] = []
    for p in points:
        if all(max(abs(p[0] - q[0]), abs(p[1] - q[1])) > tol for q in kept):
            kept.append(p)
    return kept


def _keeps_middle(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Monotone-chain test: does the chain o -> a -> b keep its middle point a?

    a is dropped on a right turn or an exact straight line (cross <= 0), and on a nearly
    straight line (cross <= TURN_REL |a - o| |b - o|) when a lies between o and b
    ((a - o) . (b - a) > 0). A nearly collinear hairpin (b back past o, which the x-order
    produces on a nearly vertical edge, x values ~1e-14 apart) keeps a: there a is the
    edge's extreme point, a real corner.
    """
    ax, ay = a[0] - o[0], a[1] - o[1]
    bx, by = b[0] - o[0], b[1] - o[1]
    cross = ax * by - ay * bx
    if cross <= 0.0:
        return False
    if cross > TURN_REL * math.sqrt((ax * ax + ay * ay) * (bx * bx + by * by)):
        return True
    return ax * (bx - ax) + ay * (by - ay) <= 0.0


def convex_hull(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Counter-clockwise convex hull (Andrew's monotone chain).

    Near-duplicates are merged first (``merge_near_duplicates``) and collinear points dropped
    by a relative test (``_keeps_middle``): scale-free, so forces ~1e-14 apart beside a real
    corner no longer make the corner look collinear.
    """
    pts = sorted(merge_near_duplicates(points))
    if len(pts) <= 2:
        return pts
    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and not _keeps_middle(lower[-2], lower[-1], p):
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and not _keeps_middle(upper[-2], upper[-1], p):
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def polygon_area(vertices: list[tuple[float, float]]) -> float:
    """Signed shoelace area (positive for counter-clockwise)."""
    n = len(vertices)
    s = 0.0
    for i in range(n):
        x0, y0 = vertices[i]
        x1, y1 = vertices[(i + 1) % n]
        s += x0 * y1 - x1 * y0
    return 0.5 * s


def inflate_degenerate(
    vertices: list[tuple[float, float]], half_width: float
) -> list[tuple[float, float]]:
    """A CCW rectangle of the given half-width around the farthest pair of points.

    Used when the hull is a segment or a point (zero area).
    """
    best = (0.0, 0, 0)
    n = len(vertices)
    for i in range(n):
        for j in range(i + 1, n):
            dx = vertices[j][0] - vertices[i][0]
            dy = vertices[j][1] - vertices[i][1]
            d2 = dx * dx + dy * dy
            if d2 > best[0]:
                best = (d2, i, j)
    p = vertices[best[1]]
    q = vertices[best[2]]
    length = math.sqrt(best[0])
    if length > 1e-12:
        ex, ey = (q[0] - p[0]) / length, (q[1] - p[1]) / length
    else:
        ex, ey = 1.0, 0.0
    nx, ny = -ey, ex
    w = half_width
    return [
        (p[0] - w * ex - w * nx, p[1] - w * ey - w * ny),
        (q[0] + w * ex - w * nx, q[1] + w * ey - w * ny),
        (q[0] + w * ex + w * nx, q[1] + w * ey + w * ny),
        (p[0] - w * ex + w * nx, p[1] - w * ey + w * ny),
    ]


class AfvConstraint(ConstraintSet):
    """The paper's real-time attainable force volume as K = 24 half-planes per wheel."""

    name = "afv"
    rows_per_wheel = N_POINTS

    def __init__(self, cal: Calibration) -> None:
        super().__init__()
        c = cal
        self.cs = float(c.cs_per_fz)
        self.ca = float(c.ca_per_fz)
        self.radius_m = float(c.wheel_radius_m)
        self.inertia = float(c.wheel_inertia_kgm2)
        period = float(c.period_s)
        self.torque_max = float(c.torque_max_nm)
        self.torque_rate_per_s = float(c.torque_rate_nm_per_period) / period
        self.steer_max = float(c.steer_max_rad)
        self.steer_rate_per_s = float(c.steer_rate_rad_per_period) / period
        self.kappa_min = max(float(c.alloc_afv_kappa_min), KAPPA_FLOOR)
        self.kappa_max = float(c.alloc_afv_kappa_max)
        self.v_min = float(c.alloc_afv_v_min_mps)
        self.inflate = float(c.alloc_afv_inflate)
        self.x_m = np.array(c.wheel_x_m, dtype=float)
        self.y_m = np.array(c.wheel_y_m, dtype=float)
        self._vertices = np.zeros((4, N_POINTS, 2))
        self._kappa = np.zeros((4, N_POINTS))
        self._alpha = np.zeros((4, N_POINTS))
        # diagnostics of the last cycle (per wheel)
        self.kappa_range = np.zeros((4, 2))
        self.alpha_range = np.zeros((4, 2))
        self.degenerate = np.zeros(4, dtype=np.bool_)
        self._params = np.array([
            self.cs, self.ca, self.radius_m, self.inertia, self.torque_max,
            self.torque_rate_per_s, self.steer_max, self.steer_rate_per_s, self.kappa_min,
            self.kappa_max, self.v_min, self.inflate,
        ])

    # -- windows (eqs. 27-36) -----------------------------------------------------------------
    def windows(
        self, inp: ConstraintInputs
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(kappa_lo, kappa_hi, alpha_lo, alpha_hi), each (4,), for the next period."""
        dt = _finite_scalar(inp.period_s, 0.01)
        dt = dt if dt > 0.0 else 0.01
        torque = _finite(inp.torque_nm)
        dT = self.torque_rate_per_s * dt
        t_lo = np.maximum(-self.torque_max, torque - dT)
        t_hi = np.minimum(self.torque_max, torque + dT)
        t_lo = np.minimum(t_lo, t_hi)
        vx = _finite_scalar(inp.vx_mps)
        vy = _finite_scalar(inp.vy_mps)
        r = _finite_scalar(inp.yaw_rate_rad_s)
        steer = _finite(inp.steer_rad)
        vxp = vx - r * self.y_m
        vyp = vy + r * self.x_m
        vxw = vxp * np.cos(steer) + vyp * np.sin(steer)
        den = np.maximum(np.abs(vxw), self.v_min)
        omega = _finite(inp.wheel_speed_rad_s)
        fx = _finite(inp.fx_prev_n)
        k = dt / self.inertia
        rr = self.radius_m
        base = omega - k * fx * rr
        k_lo = ((base + k * t_lo) * rr - vxw) / den
        k_hi = ((base + k * t_hi) * rr - vxw) / den
        k_lo = np.clip(k_lo, self.kappa_min, self.kappa_max)
        k_hi = np.clip(k_hi, self.kappa_min, self.kappa_max)
        dd = self.steer_rate_per_s * dt
        d_lo = np.maximum(-self.steer_max, steer - dd)
        d_hi = np.minimum(self.steer_max, steer + dd)
        d_lo = np.minimum(d_lo, d_hi)
        beta = np.arctan2(vyp, np.maximum(vxp, self.v_min))
        return k_lo, k_hi, beta - d_hi, beta - d_lo

    # -- Table II -------------------------------------------------------------------------------
    def _saturation_kappa(self, alpha: np.ndarray, kappa_c: np.ndarray, k_lo: np.ndarray,
                          k_hi: np.ndarray, mu: float) -> np.ndarray:
        """Table II's kappa_new for corners (alpha, kappa_c): see module docstring, step 4."""
        one = 1.0 + kappa_c
        sx = kappa_c / one
        t2 = np.tan(alpha) ** 2
        c2t2 = self.ca * self.ca * t2
        gam2 = (self.cs * sx) ** 2 + c2t2 * (1.0 - sx) ** 2
        sliding = gam2 > 9.0 * mu * mu
        if not sliding.any():
            return kappa_c
        a = self.cs * self.cs + c2t2
        disc = 9.0 * mu * mu * a - self.cs * self.cs * c2t2
        root = np.sqrt(np.maximum(disc, 0.0))
        s1 = (c2t2 - root) / a
        s2 = (c2t2 + root) / a
        sx_lo = k_lo / (1.0 + k_lo)
        sx_hi = k_hi / (1.0 + k_hi)
        ok1 = (disc >= 0.0) & (s1 >= sx_lo) & (s1 <= sx_hi)
        ok2 = (disc >= 0.0) & (s2 >= sx_lo) & (s2 <= sx_hi)
        d1 = np.where(ok1, np.abs(s1 - sx), np.inf)
        d2 = np.where(ok2, np.abs(s2 - sx), np.inf)
        s_new = np.where(d1 <= d2, s1, s2)
        has = ok1 | ok2
        k_new = np.where(has, s_new / (1.0 - np.minimum(s_new, 1.0 - 1e-12)), kappa_c)
        return np.where(sliding, np.clip(k_new, k_lo, k_hi), kappa_c)

    def slip_points(self, k_lo: np.ndarray, k_hi: np.ndarray, a_lo: np.ndarray, a_hi: np.ndarray,
                    mu: float) -> tuple[np.ndarray, np.ndarray]:
        """(kappa, alpha), each (4, 24): A1..A8 of Table II, then 16 window-edge samples
        placed evenly along the force-space image of each edge (module docstring, step 5)."""
        k0 = np.clip(0.0, k_lo, k_hi)
        a0 = np.clip(0.0, a_lo, a_hi)
        kap = self._kappa
        alp = self._alpha
        # columns 0..7: A1..A8 of Table II
        alp[:, 0], kap[:, 0] = a_hi, k0                                            # A1
        alp[:, 1], kap[:, 1] = a_hi, self._saturation_kappa(a_hi, k_hi, k_lo, k_hi, mu)  # A2
        alp[:, 2], kap[:, 2] = a0, k_hi                                            # A3
        alp[:, 3], kap[:, 3] = a_lo, self._saturation_kappa(a_lo, k_hi, k_lo, k_hi, mu)  # A4
        alp[:, 4], kap[:, 4] = a_lo, k0                                            # A5
        alp[:, 5], kap[:, 5] = a_lo, self._saturation_kappa(a_lo, k_lo, k_lo, k_hi, mu)  # A6
        alp[:, 6], kap[:, 6] = a0, k_lo                                            # A7
        alp[:, 7], kap[:, 7] = a_hi, self._saturation_kappa(a_hi, k_lo, k_lo, k_hi, mu)  # A8
        # columns 8..23: four samples on each edge (alpha = a_hi, alpha = a_lo, kappa = k_hi,
        # kappa = k_lo), spread evenly along the edge's image in force space
        tj = np.arange(EDGE_PRESAMPLES + 1) / EDGE_PRESAMPLES
        dk = k_hi - k_lo
        da = a_hi - a_lo
        edges = ((8, a_hi, a_hi, k_lo, k_hi), (12, a_lo, a_lo, k_lo, k_hi),
                 (16, a_lo, a_hi, k_hi, k_hi), (20, a_lo, a_hi, k_lo, k_lo))
        for col, e_a0, e_a1, e_k0, e_k1 in edges:
            kk = e_k0[:, None] + tj * (e_k1 - e_k0)[:, None]
            aa = e_a0[:, None] + tj * (e_a1 - e_a0)[:, None]
            ux, uy = brush_forces(kk, aa, 1.0 / mu, mu, self.cs, self.ca)
            for w in range(4):
                ts = np.array(edge_sample_params(ux[w], uy[w]))
                if col < 16:
                    alp[w, col:col + 4] = e_a0[w]
                    kap[w, col:col + 4] = k_lo[w] + ts * dk[w]
                else:
                    alp[w, col:col + 4] = a_lo[w] + ts * da[w]
                    kap[w, col:col + 4] = e_k0[w]
        return kap, alp

    # -- ConstraintSet --------------------------------------------------------------------------
    def kernel_inputs(self, inputs: ConstraintInputs | None) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float, float, float
    ]:
        """The cycle's inputs as ``afv_kernel_guarded`` takes them, before mu: four
        contiguous float64 (4,) arrays and four floats (the kernel replaces non-finite
        values itself; only shape and type are fixed here)."""
        if inputs is None:
            raise ValueError("the afv constraint set needs ConstraintInputs every cycle")
        inp = inputs
        return (_c4(inp.torque_nm), _c4(inp.steer_rad), _c4(inp.wheel_speed_rad_s),
                _c4(inp.fx_prev_n), float(inp.vx_mps), float(inp.vy_mps),
                float(inp.yaw_rate_rad_s), float(inp.period_s))

    @property
    def kernel_arrays(self) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
        np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
    ]:
        """The kernel's arguments after mu: constants, wheel positions and the arrays it
        fills (slip points, half-planes, vertices, interior points, windows, flags)."""
        return (self._params, self.x_m, self.y_m, self._kappa, self._alpha, self.normals,
                self.offsets, self._vertices, self.interior, self.kappa_range,
                self.alpha_range, self.degenerate)

    def prepare(self, fz_hat: np.ndarray, mu: float, inputs: ConstraintInputs | None) -> None:
        """This cycle's AFV, by the compiled kernel (same result as ``prepare_reference``)."""
        afv_kernel_guarded(*self.kernel_inputs(inputs), float(mu), *self.kernel_arrays)

    def prepare_reference(
        self, fz_hat: np.ndarray, mu: float, inputs: ConstraintInputs | None
    ) -> None:
        """The same construction in numpy and plain Python (readable; slower)."""
        if inputs is None:
            raise ValueError("the afv constraint set needs ConstraintInputs every cycle")
        k_lo, k_hi, a_lo, a_hi = self.windows(inputs)
        self.kappa_range[:, 0], self.kappa_range[:, 1] = k_lo, k_hi
        self.alpha_range[:, 0], self.alpha_range[:, 1] = a_lo, a_hi
        kap, alp = self.slip_points(k_lo, k_hi, a_lo, a_hi, mu)
        # normalised forces u = f / (mu Fz): the brush model with Fz = 1 / mu
        ux, uy = brush_forces(kap, alp, 1.0 / mu, mu, self.cs, self.ca)
        self.set_points(ux, uy)

    def set_points(self, ux: np.ndarray, uy: np.ndarray) -> None:
        """Hull of (4, N) scaled force points -> half-planes, interior points, polygons."""
        xs = ux.tolist()
        ys = uy.tolist()
        normals = self.normals
        offsets = self.offsets
        for w in range(4):
            hull = convex_hull(list(zip(xs[w], ys[w], strict=True)))
            degenerate = len(hull) < 3 or polygon_area(hull) < AREA_MIN
            if degenerate:
                hull = inflate_degenerate(hull, self.inflate)
            self.degenerate[w] = degenerate
            n = len(hull)
            sx = sy = 0.0
            for i in range(n):
                px, py = hull[i]
                qx, qy = hull[(i + 1) % n]
                dx, dy = qx - px, qy - py
                inv = 1.0 / math.sqrt(dx * dx + dy * dy)
                nx, ny = dy * inv, -dx * inv
                normals[w, i, 0] = nx
                normals[w, i, 1] = ny
                offsets[w, i] = nx * px + ny * py
                self._vertices[w, i, 0] = px
                self._vertices[w, i, 1] = py
                sx += px
                sy += py
            normals[w, n:] = normals[w, 0]
            offsets[w, n:] = offsets[w, 0]
            self._vertices[w, n:] = self._vertices[w, n - 1]
            self.interior[w, 0] = sx / n
            self.interior[w, 1] = sy / n

    def polygons(self) -> np.ndarray:
        return self._vertices.copy()

    def scaled_polygons(self, scale: np.ndarray) -> np.ndarray:
        return scale_vertices(self._vertices, scale)
