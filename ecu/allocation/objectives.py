"""Allocation objectives J_z (eqs. 19-20) and J_d (eqs. 22-23), built in scaled variables.

Physical objective (newtons, newton-metres, seconds)::

    J_phys = sum_k w_k^2 (d_k - (M f)_k)^2 + k_gamma^2 ||W_f f||^2
             [+ k_d^2 ||W_df (f - f_prev)||^2   for J_d]

with W_f = diag(1/(mu Fz_hat_i)) (eq. 20), W_df = diag(1/omega) = diag(tau) (eq. 23) and demand
weights w = (w_fx, w_fy, w_mz) (1, 1, 1 in the paper). Scaled problem (NOTES section 5):
u = f / s with s_i = mu Fz_hat_i, demand d~ = D^-1 d with D = diag(m g, m g, m g l). Then
J_phys = (m g)^2 J~ with

    J~ = sum_k q_k (d~_k - (M~ u)_k)^2 + rho ||u||^2 + sum_i v_i (u_i - u_prev_i)^2,
    M~ = D^-1 M S,  q = (w_fx^2, w_fy^2, w_mz^2 l^2),  rho = (k_gamma / (m g))^2,
    v_i = (k_d tau_i s_i / (m g))^2,

so the minimiser is the physical one, exactly. piqp minimises 1/2 u'Pu + c'u, hence
P = 2 (M~' Q M~ + rho I + V) and c = -2 (M~' Q d~ + V u_prev).

Move suppression (:func:`move_term`, added to P and c once the cycle's constraint set is
known; both objectives; not in the paper): where a tire's allocation lies on its bound the
demand no longer pins it down (fx is almost free on a bound near pure lateral saturation,
rho is tiny), so the optimum slides or hops along the bound from period to period.
"""

from __future__ import annotations

import numpy as np

from ecu.numeric import V_MIN_MPS

_DIAG = np.arange(8)
"""Speed floor for relaxation time constants sigma/|vx| (a tire at rest has none)."""


def force_time_constants(
    tau_drive_s: float,
    tau_brake_s: float,
    tau_steer_s: float,
    relaxation_x_m: np.ndarray,
    relaxation_y_m: np.ndarray,
    vx_mps: float,
    fx_ref_n: np.ndarray,
    out: np.ndarray | None = None,
    brake_from_n: float = 0.0,
) -> np.ndarray:
    """Merged time constants (8,) of each tire force: actuator tau + relaxation length/|vx|.

    fx uses the drive motor's tau, and the friction brake's where fx_ref is below
    -``brake_from_n`` (the motor's regenerative capacity as a force, regen_limit / r: the
    motor brakes down to it, docs/plant.md; 0 = every braking force is the brake's). With
    0 the weight jumped 16-fold each time a wheel's force crossed zero, and the allocation
    with it, period after period. fy uses the steering actuator's tau. Bandwidth
    omega = 1/tau (eq. 23, merging small time constants as in the paper's ref. [22]).
    """
    tau = np.empty(8) if out is None else out
    inv_v = 1.0 / max(abs(vx_mps), V_MIN_MPS)
    tau[0::2] = np.where(fx_ref_n >= -brake_from_n, tau_drive_s, tau_brake_s) + \
        relaxation_x_m * inv_v
    tau[1::2] = tau_steer_s + relaxation_y_m * inv_v
    return tau


class Objective:
    """J_z: demand tracking plus adhesion utilisation (eqs. 19-20)."""

    name = "jz"

    def __init__(self, k_gamma: float, demand_weights: np.ndarray, force_scale_n: float,
                 moment_scale_m: float) -> None:
        self.k_gamma = float(k_gamma)
        self.force_scale_n = float(force_scale_n)
        self.moment_scale_m = float(moment_scale_m)
        w = np.asarray(demand_weights, dtype=float)
        self.q = np.array([w[0] ** 2, w[1] ** 2, (w[2] * moment_scale_m) ** 2])
        self.rho = (self.k_gamma / self.force_scale_n) ** 2
        self.v = np.zeros(8)
        self._mq = np.empty((8, 3))
        # v_i = (rate_gain tau_i s_i)^2: k_d / (m g) for J_d, 0 for J_z (the compiled build)
        self.rate_gain = 0.0

    def rate_weights(self, scale: np.ndarray, tau_s: np.ndarray) -> np.ndarray:
        """Scaled weights v_i of the rate term (zero for J_z)."""
        del scale, tau_s
        return self.v

    def build(self, m_scaled: np.ndarray, d_scaled: np.ndarray, u_prev: np.ndarray,
              scale: np.ndarray, tau_s: np.ndarray, P: np.ndarray, c: np.ndarray) -> None:
        """Fill P (8, 8, Fortran order) and c (8,) in place for the scaled problem."""
        v = self.rate_weights(scale, tau_s)
        mq = self._mq
        np.multiply(m_scaled.T, self.q, out=mq)
        np.matmul(mq, m_scaled, out=P)
        P *= 2.0
        if P.flags.c_contiguous or P.flags.f_contiguous:
            diag = P.ravel(order="K")[::9]  # a view of the diagonal: no fancy indexing
            diag += 2.0 * (self.rho + v)
        else:
            P[_DIAG, _DIAG] += 2.0 * (self.rho + v)
        np.matmul(mq, d_scaled, out=c)
        c += v * u_prev
        c *= -2.0


class DynamicsObjective(Objective):
    """J_d: J_z plus the actuator-bandwidth penalty k_d^2 ||W_df (f - f_prev)||^2 (eqs. 22-23)."""

    name = "jd"

    def __init__(self, k_gamma: float, k_d: float, demand_weights: np.ndarray,
                 force_scale_n: float, moment_scale_m: float) -> None:
        super().__init__(k_gamma, demand_weights, force_scale_n, moment_scale_m)
        self.k_d = float(k_d)
        self.rate_gain = self.k_d / self.force_scale_n

    def rate_weights(self, scale: np.ndarray, tau_s: np.ndarray) -> np.ndarray:
        t = (self.k_d / self.force_scale_n) * tau_s * scale
        np.multiply(t, t, out=self.v)
        return self.v


def move_term(f_prev: np.ndarray, scale_prev: np.ndarray, scale: np.ndarray,
              normals: np.ndarray, offsets: np.ndarray, move_weight: float,
              util_start: float, radial_share: float, P: np.ndarray, c: np.ndarray) -> None:
    """Add the move-suppression term to P (8, 8) and c (8,) in place (readable reference of
    ``_qp_kernel.add_move_term``).

    Anchor a_w = f_prev_w / scale_prev_w, the previous allocation as a utilisation (so a
    tire at its limit stays there while its load changes; scale where scale_prev is not
    positive, i.e. before the first cycle). Weight r_w = W_r g(p_w), p_w = |a_w|,
    g(p) = clip((p - u_0) / (1 - u_0), 0, 1): zero below u_0 of the friction circle, so in
    the linear range J_z and J_d are the paper's. The term is
    r_w [(t_w . (u_w - a_w))^2 + k (n_w . (u_w - a_w))^2] with n_w the (unit) normal of the
    half-plane n . u <= h of the wheel's set nearest to a_w (the edge it sits on), t_w along
    that edge, k = ``radial_share`` (0: only the slide along the bound is penalised; the
    tire may still leave the bound, or be pushed back by it, at once). As the 2x2 block
    B_w = r_w (I - (1 - k) n n') around a_w: P += 2 B_w, c -= 2 B_w a_w.
    """
    if move_weight <= 0.0:
        return
    for w in range(4):
        j = 2 * w
        s_prev = scale_prev[j] if scale_prev[j] > 0.0 else scale[j]
        a = f_prev[j:j + 2] / s_prev
        i = int(np.argmin(offsets[w] - normals[w] @ a))
        p = float(np.hypot(a[0], a[1]))
        g = min(max((p - util_start) / (1.0 - util_start), 0.0), 1.0)
        r = move_weight * g
        if r > 0.0:
            n = normals[w, i]
            B = r * (np.eye(2) - (1.0 - radial_share) * np.outer(n, n))
            P[j:j + 2, j:j + 2] += 2.0 * B
            c[j:j + 2] -= 2.0 * (B @ a)


def null_term(m_scaled: np.ndarray, null_weight: float, P: np.ndarray) -> None:
    """Add the null-space workload term to P (8, 8) in place (readable reference of
    ``_qp_kernel.add_null_term``).

    The term is w ||N'u||^2 = w u' (I - M~^+ M~) u, N an orthonormal basis of null(M~):
    a workload weight that acts only on the force distributions the demand does not see
    (M~ N = 0), so the demand tracking and the unconstrained J_z optimum (which lies in
    M~'s row space) are untouched, while the flat set of a saturated allocation gets a
    curvature w instead of rho. Not in the paper; w = 0 is the paper's objective.
    """
    if null_weight <= 0.0:
        return
    n = np.linalg.svd(m_scaled)[2][m_scaled.shape[0]:].T  # (8, 5) orthonormal null basis
    P += 2.0 * null_weight * (n @ n.T)
