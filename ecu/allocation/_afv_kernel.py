"""Compiled (numba) kernel of the AFV construction: the hot path of ``afv.AfvConstraint``.

It does exactly what ``AfvConstraint.prepare_reference`` does with numpy and Python (windows
of eqs. 27-36, Table II with kappa_new, edge samples spread along the force-space image of
each window edge (``afv.edge_sample_params``), brush model, merge of near-duplicates,
monotone-chain hull with the relative collinearity test, inflation of degenerate hulls,
half-planes), in one call without allocation; the test suite checks the
two against each other. Compiled on first use and cached on disk (``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..tire import KAPPA_FLOOR
from .afv_constants import (
    AREA_MIN,
    EDGE_PRESAMPLES,
    LEN_MIN,
    MERGE_REL,
    N_POINTS,
    TURN_MIN,
    TURN_REL,
)

# slip angle of columns 0..15: 1 a_hi, -1 a_lo, 0 the window's point nearest 0 (A1..A8, then
# the four samples on the edge alpha = a_hi and the four on alpha = a_lo)
_ALPHA_OF_COLUMN = np.array([1, 1, 0, -1, -1, -1, 0, 1, 1, 1, 1, 1, -1, -1, -1, -1])


@njit(cache=True)
def _sat_kappa(t: float, kc: float, klo: float, khi: float, mu: float, cs: float,
               ca: float) -> float:
    """Table II's kappa_new of the corner (alpha, kc), t = tan(alpha) (``afv``'s
    ``_saturation_kappa`` per element)."""
    sx = kc / (1.0 + kc)
    c2t2 = ca * ca * t * t
    gam2 = (cs * sx) ** 2 + c2t2 * (1.0 - sx) ** 2
    if gam2 <= 9.0 * mu * mu:
        return kc
    a = cs * cs + c2t2
    disc = 9.0 * mu * mu * a - cs * cs * c2t2
    if disc < 0.0:
        return kc
    root = math.sqrt(disc)
    s1 = (c2t2 - root) / a
    s2 = (c2t2 + root) / a
    sxlo = klo / (1.0 + klo)
    sxhi = khi / (1.0 + khi)
    best = -1.0
    dbest = 1e300
    found = False
    for s in (s1, s2):
        if sxlo <= s <= sxhi:
            d = abs(s - sx)
            if d < dbest:
                dbest = d
                best = s
                found = True
    if not found:
        return kc
    best = min(best, 1.0 - 1e-12)
    k = best / (1.0 - best)
    return min(max(k, klo), khi)


@njit(cache=True)
def _brush_u_tan(kappa: float, tan_alpha: float, mu: float, cs_per_fz: float,
                 ca_per_fz: float) -> tuple[float, float]:
    """``ecu.tire.brush_u`` with tan(alpha) given: the same arithmetic, for the many points
    that share a slip angle (tan is the costliest operation of the polygon)."""
    one = 1.0 + max(kappa, KAPPA_FLOOR)
    gx = cs_per_fz * (one - 1.0) / one
    gy = ca_per_fz * tan_alpha / one
    g = math.sqrt(gx * gx + gy * gy) / (3.0 * mu)
    if g <= 1e-12:
        return gx / mu, -gy / mu
    gc = min(g, 1.0)
    util = 1.0 - (1.0 - gc) ** 3
    k = util / (3.0 * mu * g)
    return k * gx, -k * gy


@njit(cache=True)
def _edge_params(ex: np.ndarray, ey: np.ndarray, seg: np.ndarray, turn: np.ndarray,
                 out: np.ndarray) -> None:
    """out[0:4] = edge parameters of the four samples on an edge whose force polyline through
    EDGE_PRESAMPLES + 1 equally spaced slip points is ex, ey: equal parts of arc length /
    total + turning angle / total (same arithmetic as ``afv.edge_sample_params``)."""
    m = EDGE_PRESAMPLES
    total_len = 0.0
    for j in range(m):
        dx = ex[j + 1] - ex[j]
        dy = ey[j + 1] - ey[j]
        seg[j] = math.sqrt(dx * dx + dy * dy)
        total_len += seg[j]
        turn[j] = 0.0
    if total_len < LEN_MIN:
        for q in range(4):
            out[q] = 0.2 * (q + 1)
        return
    total_turn = 0.0
    for j in range(m - 1):
        if seg[j] * seg[j + 1] > LEN_MIN * LEN_MIN:
            dx0 = ex[j + 1] - ex[j]
            dy0 = ey[j + 1] - ey[j]
            dx1 = ex[j + 2] - ex[j + 1]
            dy1 = ey[j + 2] - ey[j + 1]
            cr = dx0 * dy1 - dy0 * dx1
            dt = dx0 * dx1 + dy0 * dy1
            a = abs(math.atan2(cr, dt))
            turn[j] += 0.5 * a
            turn[j + 1] += 0.5 * a
            total_turn += a
    use_turn = total_turn > TURN_MIN
    total = 0.0
    for j in range(m):
        v = seg[j] / total_len
        if use_turn:
            v += turn[j] / total_turn
        seg[j] = v  # seg now holds the measure of segment j
        total += v
    j = 0
    cum = 0.0
    for q in range(4):
        target = (0.2 * (q + 1)) * total
        while j < m - 1 and cum + seg[j] < target:
            cum += seg[j]
            j += 1
        r = (target - cum) / seg[j] if seg[j] > 0.0 else 0.0
        r = min(max(r, 0.0), 1.0)
        out[q] = (j + r) / m


@njit(cache=True)
def _keeps_middle(ox: float, oy: float, ax: float, ay: float, bx: float, by: float) -> bool:
    """Monotone-chain test o -> a -> b, the same arithmetic as ``afv._keeps_middle``."""
    ax = ax - ox
    ay = ay - oy
    bx = bx - ox
    by = by - oy
    cross = ax * by - ay * bx
    if cross <= 0.0:
        return False
    if cross > TURN_REL * math.sqrt((ax * ax + ay * ay) * (bx * bx + by * by)):
        return True
    return ax * (bx - ax) + ay * (by - ay) <= 0.0


@njit(cache=True)
def afv_kernel(
    torque: np.ndarray, steer: np.ndarray, omega: np.ndarray, fx_prev: np.ndarray, vx: float,
    vy: float, yaw_rate: float, dt: float, mu: float, params: np.ndarray, x_m: np.ndarray,
    y_m: np.ndarray, kap: np.ndarray, alp: np.ndarray, normals: np.ndarray,
    offsets: np.ndarray, vertices: np.ndarray, interior: np.ndarray, krange: np.ndarray,
    arange_: np.ndarray, degenerate: np.ndarray,
) -> None:
    """Fill kap/alp (4,24), normals (4,24,2), offsets (4,24), vertices (4,24,2), interior
    (4,2), krange/arange_ (4,2) and degenerate (4,) for one cycle. params = [cs, ca, r, I_w,
    T_max, T_rate_per_s, delta_max, delta_rate_per_s, kappa_min, kappa_max, v_min, inflate]."""
    cs, ca, rr, iw = params[0], params[1], params[2], params[3]
    tmax, trate, dmax, drate = params[4], params[5], params[6], params[7]
    kmin, kmax, vmin, infl = params[8], params[9], params[10], params[11]
    px = np.empty(N_POINTS)
    py = np.empty(N_POINTS)
    order = np.empty(N_POINTS, np.int64)
    hull = np.empty(2 * N_POINTS + 2, np.int64)
    hx = np.empty(N_POINTS)
    hy = np.empty(N_POINTS)
    edge_x = np.empty(EDGE_PRESAMPLES + 1)
    edge_y = np.empty(EDGE_PRESAMPLES + 1)
    seg = np.empty(EDGE_PRESAMPLES)
    turn = np.empty(EDGE_PRESAMPLES)
    edge_tan = np.empty(EDGE_PRESAMPLES + 1)
    ts = np.empty(4)
    for w in range(4):
        # torque window, eqs. (27)-(29)
        t_lo = max(-tmax, torque[w] - trate * dt)
        t_hi = min(tmax, torque[w] + trate * dt)
        t_lo = min(t_lo, t_hi)
        # slip-ratio window, eqs. (4), (30)-(31)
        vxp = vx - yaw_rate * y_m[w]
        vyp = vy + yaw_rate * x_m[w]
        cd = math.cos(steer[w])
        sd = math.sin(steer[w])
        vxw = vxp * cd + vyp * sd
        den = max(abs(vxw), vmin)
        base = omega[w] - dt * fx_prev[w] * rr / iw
        k_lo = ((base + dt * t_lo / iw) * rr - vxw) / den
        k_hi = ((base + dt * t_hi / iw) * rr - vxw) / den
        k_lo = min(max(k_lo, kmin), kmax)
        k_hi = min(max(k_hi, kmin), kmax)
        # steering and slip-angle windows, eqs. (32)-(36)
        d_lo = max(-dmax, steer[w] - drate * dt)
        d_hi = min(dmax, steer[w] + drate * dt)
        d_lo = min(d_lo, d_hi)
        beta = math.atan2(vyp, max(vxp, vmin))
        a_lo = beta - d_hi
        a_hi = beta - d_lo
        krange[w, 0] = k_lo
        krange[w, 1] = k_hi
        arange_[w, 0] = a_lo
        arange_[w, 1] = a_hi
        # Table II: A1..A8 in columns 0..7 (tan of each distinct slip angle once)
        k0 = min(max(0.0, k_lo), k_hi)
        a0 = min(max(0.0, a_lo), a_hi)
        tan_hi = math.tan(a_hi)
        tan_lo = math.tan(a_lo)
        alp[w, 0] = a_hi
        kap[w, 0] = k0
        alp[w, 1] = a_hi
        kap[w, 1] = _sat_kappa(tan_hi, k_hi, k_lo, k_hi, mu, cs, ca)
        alp[w, 2] = a0
        kap[w, 2] = k_hi
        alp[w, 3] = a_lo
        kap[w, 3] = _sat_kappa(tan_lo, k_hi, k_lo, k_hi, mu, cs, ca)
        alp[w, 4] = a_lo
        kap[w, 4] = k0
        alp[w, 5] = a_lo
        kap[w, 5] = _sat_kappa(tan_lo, k_lo, k_lo, k_hi, mu, cs, ca)
        alp[w, 6] = a0
        kap[w, 6] = k_lo
        alp[w, 7] = a_hi
        kap[w, 7] = _sat_kappa(tan_hi, k_lo, k_lo, k_hi, mu, cs, ca)
        # edge samples, columns 8..23: four per edge, spread along its force-space image.
        # The presample t_j of the edge (k0, a0) -> (k1, a1) is the slip point
        # (k0 + t_j (k1 - k0), a0 + t_j (a1 - a0)); on an edge along kappa that slip angle is
        # a0 + 0 (a0 - a0) for every t_j (a0 + 0.0, or NaN from a non-finite a0), and the
        # two edges along alpha share their slip angles.
        dk = k_hi - k_lo
        da = a_hi - a_lo
        for e in range(2):
            ae = a_hi if e == 0 else a_lo
            tan_e = math.tan(ae + 0.0 * (ae - ae))
            for j in range(EDGE_PRESAMPLES + 1):
                t = j / EDGE_PRESAMPLES
                edge_x[j], edge_y[j] = _brush_u_tan(k_lo + t * dk, tan_e, mu, cs, ca)
            _edge_params(edge_x, edge_y, seg, turn, ts)
            for q in range(4):
                alp[w, 8 + 4 * e + q] = ae
                kap[w, 8 + 4 * e + q] = k_lo + ts[q] * dk
        for j in range(EDGE_PRESAMPLES + 1):
            edge_tan[j] = math.tan(a_lo + (j / EDGE_PRESAMPLES) * da)
        for e in range(2):
            ke = k_hi if e == 0 else k_lo
            kc = ke + 0.0 * (ke - ke)
            for j in range(EDGE_PRESAMPLES + 1):
                edge_x[j], edge_y[j] = _brush_u_tan(kc, edge_tan[j], mu, cs, ca)
            _edge_params(edge_x, edge_y, seg, turn, ts)
            for q in range(4):
                alp[w, 16 + 4 * e + q] = a_lo + ts[q] * da
                kap[w, 16 + 4 * e + q] = ke
        # the brush forces of the 24 slip points (columns 0..15 share three slip angles)
        tan_0 = math.tan(a0)
        for j in range(N_POINTS):
            if j < 16:
                c = _ALPHA_OF_COLUMN[j]
                ta = tan_hi if c == 1 else tan_lo if c == -1 else tan_0
            else:
                ta = math.tan(alp[w, j])
            px[j], py[j] = _brush_u_tan(kap[w, j], ta, mu, cs, ca)
        # merge near-duplicates (afv.merge_near_duplicates): keep a point unless it lies
        # within MERGE_REL x extent (max-norm) of an earlier kept one
        xmin = xmax = px[0]
        ymin = ymax = py[0]
        for j in range(N_POINTS):
            xmin = min(xmin, px[j])
            xmax = max(xmax, px[j])
            ymin = min(ymin, py[j])
            ymax = max(ymax, py[j])
        tol = MERGE_REL * max(xmax - xmin, ymax - ymin)
        m = 0
        for j in range(N_POINTS):
            fresh = True
            for i in range(m):
                q = order[i]
                if max(abs(px[j] - px[q]), abs(py[j] - py[q])) <= tol:
                    fresh = False
                    break
            if fresh:
                order[m] = j
                m += 1
        # sort by (x, y): insertion sort
        for i in range(1, m):
            key = order[i]
            j = i - 1
            while j >= 0 and (px[order[j]] > px[key] or
                              (px[order[j]] == px[key] and py[order[j]] > py[key])):
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = key
        # monotone chain
        n = 0
        for i in range(m):
            p = order[i]
            while n >= 2 and not _keeps_middle(px[hull[n - 2]], py[hull[n - 2]],
                                               px[hull[n - 1]], py[hull[n - 1]], px[p], py[p]):
                n -= 1
            hull[n] = p
            n += 1
        lower = n + 1
        for i in range(m - 2, -1, -1):
            p = order[i]
            while n >= lower and not _keeps_middle(px[hull[n - 2]], py[hull[n - 2]],
                                                   px[hull[n - 1]], py[hull[n - 1]], px[p],
                                                   py[p]):
                n -= 1
            hull[n] = p
            n += 1
        n -= 1  # last point repeats the first
        nh = 0
        for i in range(n):
            hx[nh] = px[hull[i]]
            hy[nh] = py[hull[i]]
            nh += 1
        area = 0.0
        for i in range(nh):
            j = (i + 1) % nh
            area += hx[i] * hy[j] - hx[j] * hy[i]
        area *= 0.5
        if nh < 3 or area < AREA_MIN:
            degenerate[w] = True
            # farthest pair among all points, then a rectangle of half-width infl around it
            bi = 0
            bj = 0
            bd = -1.0
            for i in range(N_POINTS):
                for j in range(i + 1, N_POINTS):
                    d2 = (px[j] - px[i]) ** 2 + (py[j] - py[i]) ** 2
                    if d2 > bd:
                        bd = d2
                        bi = i
                        bj = j
            length = math.sqrt(bd)
            if length > 1e-12:
                ex = (px[bj] - px[bi]) / length
                ey = (py[bj] - py[bi]) / length
            else:
                ex = 1.0
                ey = 0.0
            nx = -ey
            ny = ex
            pxx, pyy, qx, qy = px[bi], py[bi], px[bj], py[bj]
            hx[0] = pxx - infl * ex - infl * nx
            hy[0] = pyy - infl * ey - infl * ny
            hx[1] = qx + infl * ex - infl * nx
            hy[1] = qy + infl * ey - infl * ny
            hx[2] = qx + infl * ex + infl * nx
            hy[2] = qy + infl * ey + infl * ny
            hx[3] = pxx - infl * ex + infl * nx
            hy[3] = pyy - infl * ey + infl * ny
            nh = 4
        else:
            degenerate[w] = False
        sx = 0.0
        sy = 0.0
        for i in range(nh):
            j = (i + 1) % nh
            dx = hx[j] - hx[i]
            dy = hy[j] - hy[i]
            inv = 1.0 / math.sqrt(dx * dx + dy * dy)
            normals[w, i, 0] = dy * inv
            normals[w, i, 1] = -dx * inv
            offsets[w, i] = (dy * hx[i] - dx * hy[i]) * inv
            vertices[w, i, 0] = hx[i]
            vertices[w, i, 1] = hy[i]
            sx += hx[i]
            sy += hy[i]
        for i in range(nh, N_POINTS):
            normals[w, i, 0] = normals[w, 0, 0]
            normals[w, i, 1] = normals[w, 0, 1]
            offsets[w, i] = offsets[w, 0]
            vertices[w, i, 0] = hx[nh - 1]
            vertices[w, i, 1] = hy[nh - 1]
        interior[w, 0] = sx / nh
        interior[w, 1] = sy / nh


@njit(cache=True)
def afv_kernel_guarded(
    torque_in: np.ndarray, steer_in: np.ndarray, omega_in: np.ndarray, fx_prev_in: np.ndarray,
    vx: float, vy: float, yaw_rate: float, dt: float, mu: float, params: np.ndarray,
    x_m: np.ndarray, y_m: np.ndarray, kap: np.ndarray, alp: np.ndarray, normals: np.ndarray,
    offsets: np.ndarray, vertices: np.ndarray, interior: np.ndarray, krange: np.ndarray,
    arange_: np.ndarray, degenerate: np.ndarray,
) -> None:
    """:func:`afv_kernel` behind the input guards of ``AfvConstraint.prepare``: a non-finite
    wheel value or body speed becomes 0, a non-finite or non-positive period 0.01 s."""
    torque = np.empty(4)
    steer = np.empty(4)
    omega = np.empty(4)
    fx_prev = np.empty(4)
    for w in range(4):
        torque[w] = torque_in[w] if math.isfinite(torque_in[w]) else 0.0
        steer[w] = steer_in[w] if math.isfinite(steer_in[w]) else 0.0
        omega[w] = omega_in[w] if math.isfinite(omega_in[w]) else 0.0
        fx_prev[w] = fx_prev_in[w] if math.isfinite(fx_prev_in[w]) else 0.0
    vx = vx if math.isfinite(vx) else 0.0
    vy = vy if math.isfinite(vy) else 0.0
    yaw_rate = yaw_rate if math.isfinite(yaw_rate) else 0.0
    dt = dt if math.isfinite(dt) else 0.01
    dt = dt if dt > 0.0 else 0.01
    afv_kernel(torque, steer, omega, fx_prev, vx, vy, yaw_rate, dt, mu, params, x_m, y_m,
               kap, alp, normals, offsets, vertices, interior, krange, arange_, degenerate)
