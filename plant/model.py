"""The vehicle model: one fixed internal step of the whole plant (numba kernel).

Degrees of freedom: planar x, y, yaw (eq. 1-3, body-frame velocities); sprung-body
roll about the roll axis, pitch about the ground line under the sprung CG, heave; four
unsprung vertical motions on tire springs; four wheel spins (eq. 4); four x and four y
tire deflections (transient slip, relaxation length sigma: tau = sigma/|vx|);
actuator states. See docs/plant.md for the equations and their derivation.

Integration: semi-implicit Euler (velocities first, positions with the new
velocities; trapezoidal heading and position), exact-exponential updates for the
tire deflections and the actuator lags. Deterministic; first order in dt.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from plant import layout as L  # noqa: N812
from plant.actuators import clip, steer_step, torque_step
from plant.tire import N_MF, tire_forces

N_WORK = 14  # rows of step's per-corner scratch array
_V_KIN_MIN = 0.1  # m/s, floor of |vx| in the *reported* kinematic slip ratio only


@njit(cache=True)
def step(
    s: np.ndarray,
    p: np.ndarray,
    dem_torque: np.ndarray,
    dem_steer: np.ndarray,
    mu: float,
    use_lag: bool,
    use_rate: bool,
    dt: float,
    o: np.ndarray,
    w: np.ndarray,
) -> None:
    """Advance the state ``s`` by one step ``dt`` in place; write outputs into ``o``.

    ``w`` is a (N_WORK, 4) scratch array for the per-corner intermediates (each row fully
    written before it is read within the step), so a step allocates nothing.
    """
    m = p[L.P_M]
    ms = p[L.P_MS]
    mu_w = p[L.P_MU]
    g = p[L.P_G]
    R = p[L.P_R]
    hb = p[L.P_HALF_TRACK]
    H = p[L.P_H]
    hp = p[L.P_HPRIME]
    iw = p[L.P_IW]
    kt = p[L.P_KT]
    ct = p[L.P_CT]
    vblend = p[L.P_V_BLEND]
    tire_model = int(p[L.P_TIRE_MODEL])
    mf = p[L.P_MF : L.P_MF + N_MF]

    # ---- 1. actuators (continuous-time limits, every internal step) ----
    for i in range(4):
        wspeed = abs(s[L.OMEGA + i]) * R
        regen = p[L.P_REGEN] * min(1.0, wspeed / p[L.P_REGEN_FADE])
        mo, br = torque_step(
            s[L.MOTOR + i], s[L.BRAKE + i], dem_torque[i], regen, p[L.P_T_MAX], p[L.P_T_RATE],
            p[L.P_TAU_D], p[L.P_TAU_B], dt, use_lag, use_rate,
        )
        s[L.MOTOR + i] = mo
        s[L.BRAKE + i] = br
        s[L.STEER_ACT + i] = steer_step(
            s[L.STEER_ACT + i], dem_steer[i], p[L.P_S_MAX], p[L.P_S_RATE], p[L.P_TAU_S], dt,
            use_lag, use_rate,
        )

    vx = s[L.VX]
    vy = s[L.VY]
    r = s[L.YAW_RATE]
    phi = s[L.ROLL]
    phid = s[L.ROLL_RATE]
    th = s[L.PITCH]
    thd = s[L.PITCH_RATE]
    z = s[L.HEAVE]
    zd = s[L.HEAVE_RATE]

    xi = w[0]
    yi = w[1]
    susp = w[2]
    suspd = w[3]
    fz = w[4]
    fxw = w[5]
    fyw = w[6]
    fyb = w[7]
    sx_vel = w[8]
    lam = w[9]
    sum_fx = 0.0
    sum_fy = 0.0
    sum_mz = 0.0
    sum_fz = 0.0

    # ---- 2. corners: suspension, tire load, bump steer, slips, tire forces ----
    for i in range(4):
        front = i < 2
        xi[i] = p[L.P_A] if front else -p[L.P_B]
        yi[i] = hb if i % 2 == 0 else -hb
        side = -1.0 if i % 2 == 0 else 1.0
        xs = xi[i] - p[L.P_DXS]  # relative to the sprung CG
        zb = z + yi[i] * phi - xs * th
        zbd = zd + yi[i] * phid - xs * thd
        susp[i] = s[L.ZU + i] - zb
        suspd[i] = s[L.ZU_RATE + i] - zbd
        fz0 = p[L.P_FZ0_F] if front else p[L.P_FZ0_R]
        defl = fz0 / kt - s[L.ZU + i]
        f = kt * defl - ct * s[L.ZU_RATE + i] if defl > 0.0 else 0.0
        fz[i] = f if f > 0.0 else 0.0
        sum_fz += fz[i]

        delta = s[L.STEER_ACT + i] + side * (p[L.P_BUMP_F] if front else p[L.P_BUMP_R]) * susp[i]
        c = math.cos(delta)
        sn = math.sin(delta)
        vcx = vx - r * yi[i]
        vcy = vy + r * xi[i]
        vxw = vcx * c + vcy * sn
        vyw = -vcx * sn + vcy * c
        sigx = p[L.P_SIGX_F] if front else p[L.P_SIGX_R]
        sigy = p[L.P_SIGY_F] if front else p[L.P_SIGY_R]
        absv = abs(vxw)
        sx_vel[i] = s[L.OMEGA + i] * R - vxw
        lam[i] = absv  # decay rate numerator: |vx| / sigma
        uxd = sx_vel[i] - absv * s[L.UX + i] / sigx
        uyd = vyw - absv * s[L.UY + i] / sigy
        blend = 1.0 - absv / vblend
        if blend < 0.0:
            blend = 0.0
        kap_t = (s[L.UX + i] + p[L.P_DAMP_X] * blend * uxd) / sigx
        tana_t = (s[L.UY + i] + p[L.P_DAMP_Y] * blend * uyd) / sigy
        fx_i, fy_i = tire_forces(tire_model, kap_t, tana_t, fz[i], mu, p[L.P_CS_PER_FZ],
                                 p[L.P_CA_PER_FZ], mf)
        fxw[i] = fx_i
        fyw[i] = fy_i
        fxb = fx_i * c - fy_i * sn
        fyb[i] = fx_i * sn + fy_i * c
        sum_fx += fxb
        sum_fy += fyb[i]
        sum_mz += xi[i] * fyb[i] - yi[i] * fxb

        o[L.O_KAPPA + i] = sx_vel[i] / max(absv, _V_KIN_MIN)
        o[L.O_ALPHA + i] = math.atan2(vyw, absv)
        o[L.O_KAPPA_T + i] = kap_t
        o[L.O_ALPHA_T + i] = math.atan(tana_t)
        o[L.O_STEER + i] = delta

    # ---- 3. resistance (eq. 1) ----
    f_aero = p[L.P_AERO] * vx * abs(vx)
    f_rr = p[L.P_F_RR] * sum_fz * clip(vx / p[L.P_V_RR], -1.0, 1.0)
    fx_tot = sum_fx - f_aero - f_rr

    # ---- 4. suspension forces and moments on the sprung body ----
    fs = w[10]
    m_roll = 0.0
    m_pitch = 0.0
    for i in range(4):
        front = i < 2
        j = i ^ 1
        ks = p[L.P_KS_F] if front else p[L.P_KS_R]
        cs = p[L.P_CS_F] if front else p[L.P_CS_R]
        karb = p[L.P_KARB_F] if front else p[L.P_KARB_R]
        f0 = p[L.P_F0_F] if front else p[L.P_F0_R]
        fs[i] = f0 + ks * susp[i] + cs * suspd[i] + karb * (susp[i] - susp[j])
        m_roll += yi[i] * fs[i]
        m_pitch -= (xi[i] - p[L.P_DXS]) * fs[i]

    # ---- 5. coupled planar / roll / pitch accelerations (2x2 solves) ----
    ixr = p[L.P_IXS] + ms * hp * hp
    rhs_r = m_roll + ms * g * hp * phi
    det = m * ixr - ms * ms * hp * hp
    ay = (sum_fy * ixr + ms * hp * rhs_r) / det
    phidd = (m * rhs_r + ms * hp * sum_fy) / det

    # roll-centre jacking: link force on the body at the roll centre (x_i, 0, h_rc), from
    # the quasi-static moment balance of each wheel assembly about its instant centre
    jack = w[11]
    for i in range(4):
        hrc = p[L.P_HRC_F] if i < 2 else p[L.P_HRC_R]
        jack[i] = -(hrc * (fyb[i] - mu_w * ay) + R * mu_w * ay) / yi[i]
        m_pitch -= (xi[i] - p[L.P_DXS]) * jack[i]

    iyp = p[L.P_IYS] + ms * H * H
    c21 = ms * H + 4.0 * mu_w * R
    rhs_p = m_pitch + ms * g * H * th - H * f_aero
    det = m * iyp - ms * H * c21
    ax = (fx_tot * iyp - ms * H * rhs_p) / det
    thdd = (m * rhs_p - c21 * fx_tot) / det

    rdot = sum_mz / p[L.P_IZ]

    # ---- 6. heave and unsprung vertical (roll-centre jacking via the links) ----
    sum_vert = 0.0
    zudd = w[12]
    for i in range(4):
        sum_vert += fs[i] + jack[i]
        zudd[i] = (fz[i] - mu_w * g - fs[i] - jack[i]) / mu_w
    zdd = sum_vert / ms - g

    # ---- 7. wheel spin (eq. 4) with a friction brake that sticks at standstill ----
    omd = w[13]
    for i in range(4):
        om = s[L.OMEGA + i]
        t_other = s[L.MOTOR + i] - fxw[i] * R
        tb = -s[L.BRAKE + i]  # friction torque capability >= 0
        t_f = clip(-iw * om / dt - t_other, -tb, tb)
        o[L.O_FRICTION + i] = t_f
        omd[i] = (t_other + t_f) / iw

    # ---- 8. semi-implicit Euler: velocities, then positions ----
    yaw = s[L.YAW]
    vgx0 = vx * math.cos(yaw) - vy * math.sin(yaw)
    vgy0 = vx * math.sin(yaw) + vy * math.cos(yaw)
    vx_n = vx + dt * (ax + r * vy)
    vy_n = vy + dt * (ay - r * vx)
    r_n = r + dt * rdot
    s[L.VX] = vx_n
    s[L.VY] = vy_n
    s[L.YAW_RATE] = r_n
    yaw_n = yaw + 0.5 * dt * (r + r_n)
    s[L.YAW] = yaw_n
    vgx1 = vx_n * math.cos(yaw_n) - vy_n * math.sin(yaw_n)
    vgy1 = vx_n * math.sin(yaw_n) + vy_n * math.cos(yaw_n)
    s[L.X] += 0.5 * dt * (vgx0 + vgx1)
    s[L.Y] += 0.5 * dt * (vgy0 + vgy1)

    s[L.ROLL_RATE] = phid + dt * phidd
    s[L.ROLL] = phi + dt * s[L.ROLL_RATE]
    s[L.PITCH_RATE] = thd + dt * thdd
    s[L.PITCH] = th + dt * s[L.PITCH_RATE]
    s[L.HEAVE_RATE] = zd + dt * zdd
    s[L.HEAVE] = z + dt * s[L.HEAVE_RATE]
    for i in range(4):
        s[L.ZU_RATE + i] += dt * zudd[i]
        s[L.ZU + i] += dt * s[L.ZU_RATE + i]
        s[L.OMEGA + i] += dt * omd[i]
        # tire deflections: exact exponential over dt with the new wheel speed
        front = i < 2
        sigx = p[L.P_SIGX_F] if front else p[L.P_SIGX_R]
        sigy = p[L.P_SIGY_F] if front else p[L.P_SIGY_R]
        src_x = sx_vel[i] + dt * omd[i] * R
        delta = o[L.O_STEER + i]
        vyw = -(vx - r * yi[i]) * math.sin(delta) + (vy + r * xi[i]) * math.cos(delta)
        for k in range(2):
            sig = sigx if k == 0 else sigy
            idx = (L.UX if k == 0 else L.UY) + i
            src = src_x if k == 0 else vyw
            rate = lam[i] / sig
            e = math.exp(-rate * dt)
            gain = -math.expm1(-rate * dt) / rate if rate * dt > 1e-12 else dt
            s[idx] = s[idx] * e + src * gain

    for i in range(4):
        o[L.O_FZ + i] = fz[i]
        o[L.O_FX + i] = fxw[i]
        o[L.O_FY + i] = fyw[i]
        o[L.O_SUSP + i] = susp[i]
    o[L.O_AX] = fx_tot / m  # mass-centre accelerations, eq. (1)-(2): m a = sum F
    o[L.O_AY] = sum_fy / m
    o[L.O_AZ] = zdd


@njit(cache=True)
def run(
    s: np.ndarray,
    p: np.ndarray,
    dem_torque: np.ndarray,
    dem_steer: np.ndarray,
    mu: float,
    use_lag: bool,
    use_rate: bool,
    dt: float,
    n_steps: int,
    o: np.ndarray,
) -> None:
    """Advance ``n_steps`` internal steps with the demands held (zero-order hold)."""
    w = np.empty((N_WORK, 4))
    for _ in range(n_steps):
        step(s, p, dem_torque, dem_steer, mu, use_lag, use_rate, dt, o, w)
