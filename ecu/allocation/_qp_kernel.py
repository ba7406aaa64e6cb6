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


@njit(cache=True)
def build_qp(
    d: np.ndarray, steer: np.ndarray, fz: np.ndarray, mu: float, fp: np.ndarray, vx: float,
    a: float, b: float, track: float, dinv: np.ndarray, relax_x: np.ndarray,
    relax_y: np.ndarray, tau_drive: float, tau_brake: float, tau_steer: float,
    brake_from_n: float,
    q: np.ndarray, rho: float, kd_over_fs: float, move_w: float, move_u0: float,
    move_k: float, scale_prev: np.ndarray,
    M: np.ndarray, ms: np.ndarray, ds: np.ndarray, scale: np.ndarray, u_prev: np.ndarray,
    tau: np.ndarray, P: np.ndarray, c: np.ndarray,
) -> None:
    """Fill M (3, 8), ms = D^-1 M S, ds = D^-1 d, scale, u_prev, tau (8,), P (8, 8), c (8,).

    ``kd_over_fs`` is k_d / (m g) for J_d and 0 for J_z (no rate term); ``move_w``,
    ``move_u0`` and ``move_k`` are the move-suppression weight, the utilisation where it
    starts and its radial share, its anchor fp / scale_prev (the previous utilisation; fp /
    scale where scale_prev is not positive) (:mod:`.objectives`)."""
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
    if move_w > 0.0:
        off = 1.0 - move_k
        for w in range(0, 8, 2):
            sx = scale_prev[w] if scale_prev[w] > 0.0 else scale[w]
            ax = fp[w] / sx
            ay = fp[w + 1] / sx
            p = math.hypot(ax, ay)
            g = min(max((p - move_u0) / (1.0 - move_u0), 0.0), 1.0)
            r = move_w * g
            if r > 0.0:
                nx = ax / p
                ny = ay / p
                k2 = 2.0 * r * off
                P[w, w] += 2.0 * r - k2 * (nx * nx)
                P[w, w + 1] -= k2 * (nx * ny)
                P[w + 1, w] -= k2 * (ny * nx)
                P[w + 1, w + 1] += 2.0 * r - k2 * (ny * ny)
                c[w] -= 2.0 * r * move_k * ax
                c[w + 1] -= 2.0 * r * move_k * ay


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
    q: np.ndarray, rho: float, kd_over_fs: float, move_w: float, move_u0: float,
    move_k: float, scale_prev: np.ndarray,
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
             tau_brake, tau_steer, brake_from_n, q, rho, kd_over_fs, move_w, move_u0,
             move_k, scale_prev, M, ms, ds, scale, u_prev, tau, P, c)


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
def scale_vertices(vertices: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """A new (4, K, 2) array: wheel w's scaled polygon vertices times scale[2 w] (newtons)."""
    out = np.empty_like(vertices)
    for w in range(vertices.shape[0]):
        s = scale[2 * w]
        for j in range(vertices.shape[1]):
            out[w, j, 0] = vertices[w, j, 0] * s
            out[w, j, 1] = vertices[w, j, 1] * s
    return out
