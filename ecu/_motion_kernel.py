"""Compiled (numba) path projection of ``ecu.motion.PathTracker`` (cached on disk).

The same arithmetic as ``PathTracker.project_reference``'s local search, over the path's
float64 arrays instead of Python lists; the test suite checks the two equal.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def project_window(
    x: np.ndarray, y: np.ndarray, sdx: np.ndarray, sdy: np.ndarray, sll: np.ndarray,
    px: float, py: float, lo: int, hi: int,
) -> tuple[int, float, float]:
    """Best segment in [lo, hi) for the point (px, py): index, clamped fraction, squared
    distance (first and last segments extended beyond the path's ends)."""
    last = x.shape[0] - 2
    best_i = lo
    best_w = 0.0
    best_d2 = math.inf
    for i in range(lo, hi):
        dx = sdx[i]
        dy = sdy[i]
        ll = sll[i]
        rx = px - x[i]
        ry = py - y[i]
        w = (rx * dx + ry * dy) / ll if ll > 0.0 else 0.0
        if w < 0.0 and i > 0:
            w = 0.0
        elif w > 1.0 and i < last:
            w = 1.0
        ex = rx - w * dx
        ey = ry - w * dy
        d2 = ex * ex + ey * ey
        if d2 < best_d2:
            best_i = i
            best_w = w
            best_d2 = d2
    return best_i, best_w, best_d2


@njit(cache=True)
def table_locate(axis: np.ndarray, i: int, u: float) -> tuple[int, float, bool]:
    """``motion._Table.locate``: segment index walked from i, clamped fraction, inside."""
    n = axis.shape[0]
    while i < n - 2 and u > axis[i + 1]:
        i += 1
    while i > 0 and u < axis[i]:
        i -= 1
    span = axis[i + 1] - axis[i]
    w = (u - axis[i]) / span
    inside = 0.0 <= w <= 1.0
    return i, (0.0 if w < 0.0 else (1.0 if w > 1.0 else w)), inside


@njit(cache=True)
def project_path(
    x: np.ndarray, y: np.ndarray, s: np.ndarray, sdx: np.ndarray, sdy: np.ndarray,
    sll: np.ndarray, seg_len: np.ndarray, axis: np.ndarray, cols: np.ndarray,
    state: np.ndarray, px: float, py: float, lo: int, hi: int, out: np.ndarray,
) -> None:
    """``PathTracker.project`` after the search window is known: the best segment in
    [lo, hi), the arc length and lateral error there, then heading, curvature (and its
    rate, interpolated from its own column) and speed (and its slope) from the reference
    table. state (2,) int64 holds the
    segment and the table's cached index; out (7,) receives the PathPoint fields in order
    (s, e_y, heading, curvature, dcurvature_ds, speed, dspeed_ds). seg_len holds
    ``math.hypot`` of each segment (Python's, computed once)."""
    i, w, _ = project_window(x, y, sdx, sdy, sll, px, py, lo, hi)
    state[0] = i
    dx = x[i + 1] - x[i]
    dy = y[i + 1] - y[i]
    length = seg_len[i]
    s_here = s[i] + w * (s[i + 1] - s[i])
    e_y = (-(px - x[i]) * dy + (py - y[i]) * dx) / length if length > 0.0 else 0.0
    j, wj, inside = table_locate(axis, state[1], s_here)
    state[1] = j
    out[0] = s_here
    out[1] = e_y
    span = axis[j + 1] - axis[j]
    for k in range(3):
        c0 = cols[k, j]
        c1 = cols[k, j + 1]
        v = c0 + wj * (c1 - c0)
        slope = (c1 - c0) / span if inside else 0.0
        if k == 0:
            out[2] = v
        elif k == 1:
            out[3] = v
            # the curvature rate from its own column (ecu.motion.curvature_rate)
            r0 = cols[3, j]
            out[4] = r0 + wj * (cols[3, j + 1] - r0) if inside else 0.0
        else:
            out[5] = v
            out[6] = slope


@njit(cache=True)
def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def _sat(x: float) -> float:
    return 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)


@njit(cache=True)
def _clamp(x: float, lim: float) -> float:
    """Python's min(max(x, -lim), lim), ties and all."""
    lo = -lim if -lim > x else x
    return lim if lim < lo else lo


@njit(cache=True)
def _integrate(state: float, err: float, pre: float, ki: float, limit: float, dt: float,
               axis: int, prev: np.ndarray, has_prev: bool) -> float:
    """``MotionController._integrate``; prev (6,) = achieved (3) then last demand (3)."""
    if ki <= 0.0:
        return 0.0
    out = pre + ki * state
    push = err * dt
    if (out >= limit and push > 0.0) or (out <= -limit and push < 0.0):
        push = 0.0
    elif has_prev:
        short = prev[3 + axis] - prev[axis]
        tol = 0.02 * limit
        if (short > tol and push > 0.0) or (short < -tol and push < 0.0):
            push = 0.0
    new = state + push
    return _clamp(new, limit / ki)


@njit(cache=True)
def path_demand(
    point: np.ndarray, heading: float, vx: float, vy: float, yaw_rate: float, mu: float,
    params: np.ndarray, integ: np.ndarray, prev: np.ndarray, has_prev: bool,
    out: np.ndarray,
) -> None:
    """``MotionController.step`` for a PathReference after the projection: the lateral
    sliding mode, speed PI and yaw-rate PI of eqs. (12)-(15) with conditional integration.

    point (7,): the PathPoint fields (``project_path``'s out). params: [m, dt, v_min,
    cos_min, heading_kp, smc_lambda, smc_gain, smc_boundary, roll_n, half_rho_cda, speed_kp,
    speed_ki, fx_max, yaw_inertia, yaw_kp, yaw_ki, mz_max, fy_max] (18,). integ (2,):
    the speed and yaw integrators (updated). out (8,): fx, fy, mz, e_y, e_phi, e_vx, w_ref,
    s_m."""
    m = params[0]
    dt = params[1]
    v = vx if vx > params[2] else params[2]
    s_here = point[0]
    curvature = point[3]
    dcurvature = point[4]
    speed = point[5]
    dspeed = point[6]
    e_psi = _wrap(heading - point[2])
    e_phi = -e_psi
    c = math.cos(e_phi)
    c = c if c > params[3] else params[3]
    v_ref = speed
    dv_ref = dspeed * v
    w_ref = v_ref * curvature / c + params[4] * e_phi
    dw_ref = v_ref * dcurvature * v / c + dspeed * v * curvature / c
    s_dot = vx * math.cos(e_psi) - vy * math.sin(e_psi)
    w_path = s_dot * curvature
    e_y = point[1]
    de_y = vx * math.sin(e_psi) + vy * math.cos(e_psi)
    lam = params[5]
    sigma = de_y + lam * e_y
    fy = m * v * w_path - m * lam * de_y
    fy -= params[6] * _sat(sigma / params[7])
    # speed PI with resistance feed-forward (motion.resistance_n)
    roll = params[8]
    roll = roll if vx > 0.0 else (-roll if vx < 0.0 else 0.0)
    resistance = roll + params[9] * vx * abs(vx)
    e_vx = v_ref - vx
    fx_ff = m * dv_ref - m * yaw_rate * vy + resistance
    fx_lim = mu * params[12]
    kp = params[10]
    ki = params[11]
    integ[0] = _integrate(integ[0], e_vx, fx_ff + kp * e_vx, ki, fx_lim, dt, 0, prev, has_prev)
    fx = fx_ff + kp * e_vx + ki * integ[0]
    # yaw-rate PI (eq. 15) with inertia feed-forward
    e_w = yaw_rate - w_ref
    mz_ff = params[13] * dw_ref
    mz_lim = mu * params[16]
    kp = params[14]
    ki = params[15]
    integ[1] = _integrate(integ[1], -e_w, mz_ff - kp * e_w, ki, mz_lim, dt, 2, prev, has_prev)
    mz = mz_ff - kp * e_w + ki * integ[1]
    fy_lim = mu * params[17]
    out[0] = _clamp(fx, fx_lim)
    out[1] = _clamp(fy, fy_lim)
    out[2] = _clamp(mz, mz_lim)
    out[3] = e_y
    out[4] = e_phi
    out[5] = e_vx
    out[6] = w_ref
    out[7] = s_here
