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

so the minimiser is the physical one, exactly.

Move suppression (both objectives; not in the paper): near the friction limit the demand no
longer pins a saturated tire's force down (fx is almost free on a bound near pure lateral
saturation, and rho is tiny), so the optimum slides along the bound from period to period.
The term anchors each wheel at its previous utilisation a_w = f_prev_w / (mu Fz_hat_w of
the previous period) (so that a saturated tire stays saturated while its load changes) and,
on a wheel whose previous utilisation p_w = ||a_w|| exceeds u_0 = ``move_util_start``, adds

    r_w [(t_w . (u_w - a_w))^2 + k (n_w . (u_w - a_w))^2],
    r_w = W_r g(p_w),   g(p) = clip((p - u_0) / (1 - u_0), 0, 1),

with n_w = a_w / p_w, t_w perpendicular to it, k = ``move_radial_share`` (1: every direction
alike; 0: only the slide along the friction circle, the tire may unload at once) and
W_r = ``move_weight`` on a tire at its friction limit. Zero in the linear range, so below
the limit J_z and J_d are the paper's. Per wheel the term is the 2x2 block
B_w = r_w (I - (1 - k) n_w n_w') around a_w; since B_w a_w = r_w k a_w, piqp's
1/2 u'Pu + c'u has P = 2 (M~' Q M~ + rho I + V + blockdiag(B_w)) and
c = -2 (M~' Q d~ + V u_prev + k r a).
"""

from __future__ import annotations

import numpy as np

from ecu.numeric import V_MIN_MPS

_DIAG = np.arange(8)
"""Speed floor for relaxation time constants sigma/|vx| (a tire at rest has none)."""


def move_weights(u_prev: np.ndarray, move_weight: float, util_start: float,
                 out: np.ndarray | None = None) -> np.ndarray:
    """Scaled move-suppression weights r (8,), both entries of wheel w equal to
    ``move_weight * clip((||u_prev_w|| - util_start) / (1 - util_start), 0, 1)``
    (u_prev: the anchor, the previous utilisation)."""
    r = np.zeros(8) if out is None else out
    p = np.hypot(u_prev[0::2], u_prev[1::2])
    g = np.clip((p - util_start) / (1.0 - util_start), 0.0, 1.0)
    r[0::2] = move_weight * g
    r[1::2] = r[0::2]
    return r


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
                 moment_scale_m: float, move_weight: float = 0.0,
                 move_util_start: float = 0.9, move_radial_share: float = 1.0) -> None:
        if not (move_weight >= 0.0 and 0.0 <= move_util_start < 1.0
                and 0.0 <= move_radial_share <= 1.0):
            raise ValueError("move_weight must be >= 0, move_util_start in [0, 1) and "
                             "move_radial_share in [0, 1]")
        self.move_weight = float(move_weight)
        self.move_util_start = float(move_util_start)
        self.move_radial_share = float(move_radial_share)
        self.k_gamma = float(k_gamma)
        self.force_scale_n = float(force_scale_n)
        self.moment_scale_m = float(moment_scale_m)
        w = np.asarray(demand_weights, dtype=float)
        self.q = np.array([w[0] ** 2, w[1] ** 2, (w[2] * moment_scale_m) ** 2])
        self.rho = (self.k_gamma / self.force_scale_n) ** 2
        self.v = np.zeros(8)
        self._mq = np.empty((8, 3))
        self._r = np.zeros(8)
        # v_i = (rate_gain tau_i s_i)^2: k_d / (m g) for J_d, 0 for J_z (the compiled build)
        self.rate_gain = 0.0

    def rate_weights(self, scale: np.ndarray, tau_s: np.ndarray) -> np.ndarray:
        """Scaled weights v_i of the rate term (zero for J_z)."""
        del scale, tau_s
        return self.v

    def build(self, m_scaled: np.ndarray, d_scaled: np.ndarray, u_prev: np.ndarray,
              scale: np.ndarray, tau_s: np.ndarray, P: np.ndarray, c: np.ndarray,
              u_move: np.ndarray | None = None) -> None:
        """Fill P (8, 8, Fortran order) and c (8,) in place for the scaled problem.

        u_move: the move-suppression anchor a (the previous utilisation); u_prev if None."""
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
        if self.move_weight > 0.0:
            a = u_prev if u_move is None else u_move
            r = move_weights(a, self.move_weight, self.move_util_start, out=self._r)
            k = self.move_radial_share
            for w in range(4):
                j = 2 * w
                if r[j] > 0.0:
                    n = a[j:j + 2] / float(np.hypot(a[j], a[j + 1]))
                    P[j:j + 2, j:j + 2] += 2.0 * r[j] * (np.eye(2) - (1.0 - k) * np.outer(n, n))
                    c[j:j + 2] -= 2.0 * r[j] * k * a[j:j + 2]


class DynamicsObjective(Objective):
    """J_d: J_z plus the actuator-bandwidth penalty k_d^2 ||W_df (f - f_prev)||^2 (eqs. 22-23)."""

    name = "jd"

    def __init__(self, k_gamma: float, k_d: float, demand_weights: np.ndarray,
                 force_scale_n: float, moment_scale_m: float, move_weight: float = 0.0,
                 move_util_start: float = 0.9, move_radial_share: float = 1.0) -> None:
        super().__init__(k_gamma, demand_weights, force_scale_n, moment_scale_m,
                         move_weight, move_util_start, move_radial_share)
        self.k_d = float(k_d)
        self.rate_gain = self.k_d / self.force_scale_n

    def rate_weights(self, scale: np.ndarray, tau_s: np.ndarray) -> np.ndarray:
        t = (self.k_d / self.force_scale_n) * tau_s * scale
        np.multiply(t, t, out=self.v)
        return self.v
