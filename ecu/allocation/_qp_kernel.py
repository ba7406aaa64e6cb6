"""The allocation's per-cycle QP build, compiled: effectiveness, scaling, time constants, P, c.

One kernel does what :func:`.effectiveness.effectiveness_matrix`,
:func:`.objectives.force_time_constants` and :meth:`.objectives.Objective.build` do in
turn (they stay as the readable reference; a test checks the kernel equal to them), on
sanitised inputs, writing into the allocator's preallocated arrays: no temporaries and no
numpy call overhead per cycle. The allocator's input guards, the assembly of G and h, the
half-plane violation and the scaled plot polygons are compiled here too (each beside its
numpy form, tested equal).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ecu.numeric import V_MIN_MPS

from ._afv_kernel import afv_kernel_guarded
from ._interior_kernel import interior_optimum


@njit(cache=True)
def build_qp(
    d: np.ndarray, steer: np.ndarray, fz: np.ndarray, mu: float, fp: np.ndarray, vx: float,
    a: float, b: float, track: float, dinv: np.ndarray, relax_x: np.ndarray,
    relax_y: np.ndarray, tau_drive: float, tau_brake: float, tau_steer: float,
    brake_from_n: float,
    q: np.ndarray, rho: float, kd_over_fs: float,
    M: np.ndarray, ms: np.ndarray, ds: np.ndarray, scale: np.ndarray, u_prev: np.ndarray,
    tau: np.ndarray, P: np.ndarray, c: np.ndarray,
) -> None:
    """Fill M (3, 8), ms = D^-1 M S, ds = D^-1 d, scale, u_prev, tau (8,), P (8, 8), c (8,).

    ``kd_over_fs`` is k_d / (m g) for J_d and 0 for J_z (no rate term)."""
    half = 0.5 * track
    inv_v = 1.0 / max(abs(vx), V_MIN_MPS)
    for i in range(4):
        s_i = mu * fz[i]
        scale[2 * i] = s_i
        scale[2 * i + 1] = s_i
        ci = math.cos(steer[i])
        si = math.sin(steer[i])
        x = a if i < 2 else -b
        y = half if i % 2 == 0 else -half
        j = 2 * i
        M[0, j] = ci
        M[0, j + 1] = -si
        M[1, j] = si
        M[1, j + 1] = ci
        M[2, j] = x * si - y * ci
        M[2, j + 1] = x * ci + y * si
        tau[j] = (tau_drive if fp[j] >= -brake_from_n else tau_brake) + relax_x[i] * inv_v
        tau[j + 1] = tau_steer + relax_y[i] * inv_v
    for r in range(3):
        ds[r] = d[r] * dinv[r]
        for j in range(8):
            ms[r, j] = M[r, j] * scale[j] * dinv[r]
    for j in range(8):
        u_prev[j] = fp[j] / scale[j]
    for i in range(8):
        t = kd_over_fs * tau[i] * scale[i]
        v_i = t * t
        acc_c = 0.0
        for r in range(3):
            acc_c += ms[r, i] * q[r] * ds[r]
        c[i] = -2.0 * (acc_c + v_i * u_prev[i])
        for j in range(8):
            acc = 0.0
            for r in range(3):
                acc += ms[r, i] * q[r] * ms[r, j]
            P[i, j] = 2.0 * acc
        P[i, i] += 2.0 * (rho + v_i)


@njit(cache=True)
def add_move_term(
    fp: np.ndarray, scale_prev: np.ndarray, scale: np.ndarray, normals: np.ndarray,
    offsets: np.ndarray, move_w: float, move_u0: float, move_k: float, P: np.ndarray,
    c: np.ndarray,
) -> None:
    """The move-suppression term added to P and c (:func:`.objectives.move_term`, the same
    arithmetic): per wheel, anchor a = fp / scale_prev, weight from its utilisation |a|,
    n the normal of the half-plane nearest to a, block r (I - (1 - k) n n') around a."""
    if move_w <= 0.0:
        return
    k_rows = normals.shape[1]
    for w in range(4):
        j = 2 * w
        s_prev = scale_prev[j] if scale_prev[j] > 0.0 else scale[j]
        ax = fp[j] / s_prev
        ay = fp[j + 1] / s_prev
        best = math.inf
        ib = 0
        for i in range(k_rows):
            sl = offsets[w, i] - (normals[w, i, 0] * ax + normals[w, i, 1] * ay)
            if sl < best:
                best = sl
                ib = i
        p = math.hypot(ax, ay)
        g = min(max((p - move_u0) / (1.0 - move_u0), 0.0), 1.0)
        r = move_w * g
        if r > 0.0:
            nx = normals[w, ib, 0]
            ny = normals[w, ib, 1]
            off = 1.0 - move_k
            bxx = r * (1.0 - off * nx * nx)
            bxy = r * (0.0 - off * nx * ny)
            byy = r * (1.0 - off * ny * ny)
            P[j, j] += 2.0 * bxx
            P[j, j + 1] += 2.0 * bxy
            P[j + 1, j] += 2.0 * bxy
            P[j + 1, j + 1] += 2.0 * byy
            c[j] -= 2.0 * (bxx * ax + bxy * ay)
            c[j + 1] -= 2.0 * (bxy * ax + byy * ay)


@njit(cache=True)
def add_null_term(ms: np.ndarray, null_w: float, P: np.ndarray) -> None:
    """The null-space workload term added to P (:func:`.objectives.null_term`, the same
    arithmetic): P += 2 w (I - ms' (ms ms')^-1 ms), the projector onto null(ms), with the
    3 x 3 Gram matrix inverted by its adjugate. Nothing is added for w <= 0 or a Gram
    matrix that is not numerically positive definite."""
    if null_w <= 0.0:
        return
    g00 = 0.0
    g01 = 0.0
    g02 = 0.0
    g11 = 0.0
    g12 = 0.0
    g22 = 0.0
    for j in range(ms.shape[1]):
        x = ms[0, j]
        y = ms[1, j]
        z = ms[2, j]
        g00 += x * x
        g01 += x * y
        g02 += x * z
        g11 += y * y
        g12 += y * z
        g22 += z * z
    a00 = g11 * g22 - g12 * g12
    a01 = g02 * g12 - g01 * g22
    a02 = g01 * g12 - g02 * g11
    a11 = g00 * g22 - g02 * g02
    a12 = g01 * g02 - g00 * g12
    a22 = g00 * g11 - g01 * g01
    det = g00 * a00 + g01 * a01 + g02 * a02
    if not (det > 1e-12 * (g00 * g11 * g22) and math.isfinite(det)):
        return
    inv = 1.0 / det
    n = ms.shape[1]
    for i in range(n):
        xi = ms[0, i]
        yi = ms[1, i]
        zi = ms[2, i]
        # row i of ms' Gram^-1
        t0 = (a00 * xi + a01 * yi + a02 * zi) * inv
        t1 = (a01 * xi + a11 * yi + a12 * zi) * inv
        t2 = (a02 * xi + a12 * yi + a22 * zi) * inv
        for j in range(n):
            proj = t0 * ms[0, j] + t1 * ms[1, j] + t2 * ms[2, j]
            P[i, j] -= 2.0 * null_w * proj
        P[i, i] += 2.0 * null_w


@njit(cache=True)
def _finite_or(v: float, default: float) -> float:
    return v if math.isfinite(v) else default


@njit(cache=True)
def sanitise_and_build_qp(
    d_in: np.ndarray, steer_in: np.ndarray, fz_in: np.ndarray, fp_in: np.ndarray,
    mu: float, vx: float, fz_min: float,
    a: float, b: float, track: float, dinv: np.ndarray, relax_x: np.ndarray,
    relax_y: np.ndarray, tau_drive: float, tau_brake: float, tau_steer: float,
    brake_from_n: float,
    q: np.ndarray, rho: float, kd_over_fs: float,
    d: np.ndarray, steer: np.ndarray, fz: np.ndarray, fp: np.ndarray,
    M: np.ndarray, ms: np.ndarray, ds: np.ndarray, scale: np.ndarray, u_prev: np.ndarray,
    tau: np.ndarray, P: np.ndarray, c: np.ndarray,
) -> None:
    """The allocator's input guards, then :func:`build_qp`, in one call.

    d (3,), steer (4,), fz (4,), fp (8,) receive the sanitised inputs: a non-finite demand
    or previous force becomes 0, a non-finite angle 0, a non-finite load ``fz_min``, and
    every load at least ``fz_min`` (what ``Allocator.solve``'s numpy guards do)."""
    for r in range(3):
        d[r] = _finite_or(d_in[r], 0.0)
    for i in range(4):
        steer[i] = _finite_or(steer_in[i], 0.0)
        f = _finite_or(fz_in[i], fz_min)
        fz[i] = f if f >= fz_min else fz_min
    for j in range(8):
        fp[j] = _finite_or(fp_in[j], 0.0)
    vx = _finite_or(vx, 0.0)
    build_qp(d, steer, fz, mu, fp, vx, a, b, track, dinv, relax_x, relax_y, tau_drive,
             tau_brake, tau_steer, brake_from_n, q, rho, kd_over_fs,
             M, ms, ds, scale, u_prev, tau, P, c)


@njit(cache=True)
def assemble_rows(normals: np.ndarray, offsets: np.ndarray, G: np.ndarray,
                  h: np.ndarray) -> None:
    """G, h of the QP from per-wheel half-planes: wheel w's K rows n . u_w <= h in the
    columns 2w (n_x) and 2w + 1 (n_y); G's other entries stay zero."""
    k = normals.shape[1]
    for w in range(4):
        for j in range(k):
            row = w * k + j
            G[row, 2 * w] = normals[w, j, 0]
            G[row, 2 * w + 1] = normals[w, j, 1]
            h[row] = offsets[w, j]


@njit(cache=True)
def halfplane_violation(normals: np.ndarray, offsets: np.ndarray, u: np.ndarray) -> float:
    """max over wheels and rows of n . u_w - h (``ConstraintSet.violation``, same
    arithmetic: n_x u_x, plus n_y u_y, minus h; NaN if any residual is NaN)."""
    k = normals.shape[1]
    worst = -math.inf
    for w in range(4):
        ux = u[2 * w]
        uy = u[2 * w + 1]
        for j in range(k):
            r = normals[w, j, 0] * ux
            r += normals[w, j, 1] * uy
            r -= offsets[w, j]
            if r > worst or math.isnan(r):
                worst = r
                if math.isnan(r):
                    return r
    return worst


@njit(cache=True)
def scale_vertices_into(vertices: np.ndarray, scale: np.ndarray, out: np.ndarray) -> None:
    """out (4, K, 2) = wheel w's scaled polygon vertices times scale[2 w] (newtons)."""
    for w in range(vertices.shape[0]):
        s = scale[2 * w]
        for j in range(vertices.shape[1]):
            out[w, j, 0] = vertices[w, j, 0] * s
            out[w, j, 1] = vertices[w, j, 1] * s


@njit(cache=True)
def scale_vertices(vertices: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """A new (4, K, 2) array: wheel w's scaled polygon vertices times scale[2 w] (newtons)."""
    out = np.empty_like(vertices)
    scale_vertices_into(vertices, scale, out)
    return out


# Rows of the allocator's packed per-cycle arrays (one argument each for the compiled cycle)
V8_SCALE, V8_SCALE_PREV, V8_SCALE_PREV2, V8_FP, V8_FP_PREV, V8_ANCHOR, V8_U_PREV, V8_TAU, V8_C = \
    range(9)
V4_STEER, V4_FZ, V4_RELAX_X, V4_RELAX_Y = range(4)
V3_D, V3_DS, V3_DINV = range(3)
# entries of the allocator's constants array
(K_FZ_MIN, K_A, K_B, K_TRACK, K_TAU_DRIVE, K_TAU_BRAKE, K_TAU_STEER, K_BRAKE_FROM_N, K_RHO,
 K_RATE_GAIN, K_NULL_W, K_MOVE_W, K_MOVE_U0, K_MOVE_K, K_MOVE_X) = range(15)
N_CONSTS = 15


@njit(cache=True)
def cycle_qp_objective(
    shift: bool, d_in: np.ndarray, steer_in: np.ndarray, fz_in: np.ndarray,
    fp_in: np.ndarray, mu: float, vx: float, k: np.ndarray, q: np.ndarray, v8: np.ndarray,
    v4: np.ndarray, v3: np.ndarray, M: np.ndarray, ms: np.ndarray, P: np.ndarray,
) -> None:
    """The cycle's objective in one call: (if ``shift``) the previous scale and force history
    moved back one cycle, then :func:`sanitise_and_build_qp` and :func:`add_null_term`.

    k: the constants (``K_*``); v8 (9, 8), v4 (4, 4), v3 (3, 3): the per-cycle vectors as
    rows (``V8_*``, ``V4_*``, ``V3_*``), packed so that the call has few arguments."""
    scale = v8[V8_SCALE]
    scale_prev = v8[V8_SCALE_PREV]
    scale_prev2 = v8[V8_SCALE_PREV2]
    fp = v8[V8_FP]
    fp_prev = v8[V8_FP_PREV]
    if shift:
        for j in range(8):
            scale_prev2[j] = scale_prev[j]
            scale_prev[j] = scale[j]
            fp_prev[j] = fp[j]
    sanitise_and_build_qp(d_in, steer_in, fz_in, fp_in, mu, vx, k[K_FZ_MIN], k[K_A], k[K_B],
                          k[K_TRACK], v3[V3_DINV], v4[V4_RELAX_X], v4[V4_RELAX_Y],
                          k[K_TAU_DRIVE], k[K_TAU_BRAKE], k[K_TAU_STEER], k[K_BRAKE_FROM_N],
                          q, k[K_RHO], k[K_RATE_GAIN], v3[V3_D], v4[V4_STEER], v4[V4_FZ], fp,
                          M, ms, v3[V3_DS], scale, v8[V8_U_PREV], v8[V8_TAU], P, v8[V8_C])
    add_null_term(ms, k[K_NULL_W], P)


@njit(cache=True)
def cycle_qp_constraints(
    normals: np.ndarray, offsets: np.ndarray, k: np.ndarray, v8: np.ndarray, G: np.ndarray,
    h: np.ndarray, P: np.ndarray, try_interior: bool, L: np.ndarray, x: np.ndarray,
) -> bool:
    """The rest of the cycle's QP once the constraint set is prepared, in one call.

    :func:`assemble_rows`; the move term's anchor (fp, or with move_x > 0 the extrapolated
    utilisation fp + x (fp - fp_prev scale_prev / scale_prev2), the reference path's numpy
    arithmetic op by op) and :func:`add_move_term`; then, if ``try_interior``,
    :func:`._interior_kernel.interior_optimum` into x. Returns whether x is that optimum.
    k, v8: as in :func:`cycle_qp_objective`."""
    assemble_rows(normals, offsets, G, h)
    move_w = k[K_MOVE_W]
    move_x = k[K_MOVE_X]
    c = v8[V8_C]
    if move_w > 0.0:
        fp = v8[V8_FP]
        scale_prev = v8[V8_SCALE_PREV]
        scale_prev2 = v8[V8_SCALE_PREV2]
        a = fp
        if move_x > 0.0 and scale_prev2[0] > 0.0:
            fp_prev = v8[V8_FP_PREV]
            anchor = v8[V8_ANCHOR]
            for j in range(8):
                t = fp_prev[j] * scale_prev[j]
                t = t / scale_prev2[j]
                t = fp[j] - t
                t = t * move_x
                anchor[j] = t + fp[j]
            a = anchor
        add_move_term(a, scale_prev, v8[V8_SCALE], normals, offsets, move_w, k[K_MOVE_U0],
                      k[K_MOVE_K], P, c)
    if not try_interior:
        return False
    return interior_optimum(P, v8[V8_C], G, h, L, x)


# what :func:`cycle_afv_rows` found
ROWS_PIQP, ROWS_INTERIOR, ROWS_ACCEPTED = 0, 1, 2


@njit(cache=True)
def cycle_afv_rows(
    torque: np.ndarray, steer: np.ndarray, omega: np.ndarray, fx_prev: np.ndarray, vx: float,
    vy: float, yaw_rate: float, dt: float, mu: float, params: np.ndarray, x_m: np.ndarray,
    y_m: np.ndarray, kap: np.ndarray, alp: np.ndarray, normals: np.ndarray,
    offsets: np.ndarray, vertices: np.ndarray, interior: np.ndarray, krange: np.ndarray,
    arange_: np.ndarray, degenerate: np.ndarray, k: np.ndarray, v8: np.ndarray,
    G: np.ndarray, h: np.ndarray, P: np.ndarray, try_interior: bool, L: np.ndarray,
    x: np.ndarray, accept_tol: float, f: np.ndarray, polys: np.ndarray,
) -> int:
    """The AFV set's cycle after the objective, in one call: ``AfvConstraint.prepare``'s
    kernel (:func:`._afv_kernel.afv_kernel_guarded`), then :func:`cycle_qp_constraints`.

    Returns ROWS_PIQP when x is not the exact interior optimum (piqp must solve),
    ROWS_INTERIOR when it is but the allocator does not accept it as it is (not finite, or
    :func:`halfplane_violation` above accept_tol: the fallback chain decides), and
    ROWS_ACCEPTED when it does: then f = x * scale and polys = the scaled polygon vertices
    (:func:`scale_vertices_into`), otherwise both are left untouched. The allocator's
    step-by-step arithmetic, in the same order."""
    afv_kernel_guarded(torque, steer, omega, fx_prev, vx, vy, yaw_rate, dt, mu, params, x_m,
                       y_m, kap, alp, normals, offsets, vertices, interior, krange, arange_,
                       degenerate)
    if not cycle_qp_constraints(normals, offsets, k, v8, G, h, P, try_interior, L, x):
        return ROWS_PIQP
    for j in range(8):
        if not math.isfinite(x[j]):
            return ROWS_INTERIOR
    if not halfplane_violation(normals, offsets, x) <= accept_tol:
        return ROWS_INTERIOR
    scale = v8[V8_SCALE]
    for j in range(8):
        f[j] = x[j] * scale[j]
    scale_vertices_into(vertices, scale, polys)
    return ROWS_ACCEPTED
