"""Compiled (numba) lower layer of ``ecu.actuation.Actuation`` (cached on disk).

The same arithmetic, in the same order, as the readable methods of
``ActuationReference`` (``step``, ``commands``, ``commit`` and the helpers they call), on
the actuator model's state held in small float64 arrays; the test suite checks them equal
bit for bit. One call per period does the whole stage (``actuation_step``: eq. (4)
torques, the capped inverse tire, eq. (35) targets with the eq. (37) feed-forward, the
slip limiter and eq. (24) with its observer, splits, averages, clips and reversal rule),
one more the actuator model's step at the limited commands (``actuation_commit``).

cfg (float64): the indices ``P_*`` below; its first 14 entries are [observer_gain,
act_rate_torque, act_rate_steer, lim_rate_torque, lim_rate_steer, gain_steer, gain_drive,
gain_brake, wheel_radius_m, regen_fade_mps, regen_limit_nm, lag_drive, lag_brake,
lag_steer] (what ``_policy`` / ``_predict`` / ``_horizon_cost`` read).
icfg (int64): the switches ``I_*``.
state (12, 4): the rows ``S_*``; flags (int64): the counters and set-flags ``F_*``;
hist_s / hist_t (taps, 4) the held steering / torque targets; aims_t / aims_s
(horizon + 1, 4) the targets eq. (24) aimed at, oldest first.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ecu.tire import _slip_kernel

# cfg: float parameters
P_OBSERVER_GAIN = 0
P_ACT_RATE_TORQUE = 1
P_ACT_RATE_STEER = 2
P_LIM_RATE_TORQUE = 3
P_LIM_RATE_STEER = 4
P_GAIN_STEER = 5
P_GAIN_DRIVE = 6
P_GAIN_BRAKE = 7
P_RADIUS = 8
P_REGEN_FADE = 9
P_REGEN_LIMIT = 10
P_LAG_DRIVE = 11
P_LAG_BRAKE = 12
P_LAG_STEER = 13
P_CS_PER_FZ = 14
P_CA_PER_FZ = 15
P_UTIL_MAX = 16
P_IW_OVER_R = 17
P_KAPPA_DRIVE_MAX = 18
P_KAPPA_BRAKE_MIN = 19
P_SLIP_GAIN = 20
P_SPLIT_STEER = 21
P_SPLIT_TORQUE = 22
P_V_MIN = 23
P_X = 24  # 4 entries: wheel x positions, m
P_Y = 28  # 4 entries: wheel y positions, m
P_BUMP = 32  # 4 entries: bump steer, rad/m
P_REV_FORCE = 36  # force tolerance of the reversal rule, N (0: none)
N_PARAMS = 37

# icfg: switches
I_FF = 0  # bump-steer feed-forward (steering "ff")
I_COMPENSATE = 1  # eq. (24) on
I_SPLIT_STEER = 2  # two-degree-of-freedom steering target
I_AVERAGE_STEER = 3  # two-tap (or more) steering target mean
I_SPLIT_TORQUE = 4
I_AVERAGE_TORQUE = 5
I_REVERSAL_TORQUE = 6  # horizon in periods, 0: off
I_REVERSAL_STEER = 7
I_QUADRATIC_TORQUE = 8  # reversal target along the held aims' quadratic (0: mean rate)
I_QUADRATIC_STEER = 9
N_SWITCHES = 10

# state rows
S_EST_T = 0  # observer: torque actuator estimate
S_EST_S = 1  # observer: steering actuator estimate
S_REGEN = 2  # motor braking capacity R of the last commands, Nm
S_CMD_T = 3  # last committed torque command
S_CMD_S = 4  # last committed steering command
S_STEP_T = 5  # last committed torque step
S_STEP_S = 6  # last committed steering step
S_WHEEL_VX = 7  # wheel-centre speed along the wheel (slip limiter), m/s
S_SPLIT_S = 8  # 2 rows: steering split [r_s, q]
S_SPLIT_T = 10  # 2 rows: torque split [r_s, q]
S_REV_TOL_S = 12  # steering angle of the reversal rule's force tolerance, rad
N_STATE_ROWS = 13

# flags
F_EST = 0  # estimates set
F_HIST_S = 1  # held steering targets
F_HIST_T = 2  # held torque targets
F_SPLIT_S = 3  # steering split started
F_SPLIT_T = 4  # torque split started
F_AIMS_T = 5  # held torque aims
F_AIMS_S = 6  # held steering aims
F_CMD = 7  # a command committed
F_WHEEL_VX = 8  # wheel-centre speeds set
N_FLAGS = 9

# status bits of actuation_step
STATUS_ALPHA_ZEROED = 1  # a non-finite slip angle was replaced by 0
STATUS_NONFINITE_COMMAND = 2  # a command came out non-finite

_DBL_MIN = 2.2250738585072014e-308


@njit(cache=True)
def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


@njit(cache=True)
def _dl_mul(x: float, y: float) -> tuple[float, float]:
    """Dekker's exact product (Veltkamp split): hi + lo == x y exactly."""
    t = x * 134217729.0
    xh = t - (t - x)
    xl = x - xh
    t = y * 134217729.0
    yh = t - (t - y)
    yl = y - yh
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@njit(cache=True)
def py_hypot(x: float, y: float) -> float:
    """CPython's ``math.hypot(x, y)`` (vector_norm: lossless scaling, exact squares,
    compensated sum, corrected square root), bit for bit. libm's hypot, which numba's
    ``math.hypot`` calls, differs from it in the last bit for about 0.6 % of inputs."""
    a = abs(x)
    b = abs(y)
    found_nan = a != a or b != b
    mx = 0.0
    if a > mx:
        mx = a
    if b > mx:
        mx = b
    if math.isinf(mx):
        return mx
    if found_nan:
        return math.nan
    if mx == 0.0:
        return mx
    e = math.frexp(mx)[1]
    if e < -1023:  # subnormal: a power-of-two scale would overflow, divide by the max
        csum = 1.0
        frac = 0.0
        for v in (a, b):
            v = v / mx
            v = v * v
            old = csum
            csum += v
            frac += (old - csum) + v
        return mx * math.sqrt(csum - 1.0 + frac)
    scale = math.ldexp(1.0, -e)
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    for v in (a, b):
        v = v * scale
        ph, pl = _dl_mul(v, v)
        hi = csum + ph
        lo = (csum - hi) + ph
        csum = hi
        frac1 += pl
        frac2 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    ph, pl = _dl_mul(-h, h)
    hi = csum + ph
    lo = (csum - hi) + ph
    csum = hi
    frac1 += pl
    frac2 += lo
    d = csum - 1.0 + (frac1 + frac2)
    h += d / (2.0 * h)
    return h / scale


@njit(cache=True)
def _regen_capacity(ws: float, radius: float, fade_mps: float, limit_nm: float) -> float:
    surf = abs(ws) * radius
    fade = surf / fade_mps if fade_mps > 0.0 else 1.0
    return limit_nm * (fade if fade < 1.0 else 1.0)


@njit(cache=True)
def _held_mean(hist: np.ndarray, n: int, x: np.ndarray, out: np.ndarray) -> int:
    """Append x to the held targets (oldest first, at most hist.shape[0]), write their mean
    to out (summed from 0 oldest first, as Python's ``sum``; out may be x); returns the
    new count."""
    taps = hist.shape[0]
    if n < taps:
        row = n
        n += 1
    else:
        for r in range(taps - 1):
            for i in range(4):
                hist[r, i] = hist[r + 1, i]
        row = taps - 1
    for i in range(4):
        hist[row, i] = x[i]
    for i in range(4):
        acc = 0.0
        for r in range(n):
            acc = acc + hist[r, i]
        out[i] = acc / n
    return n


@njit(cache=True)
def _push_aims(aims: np.ndarray, n_aims: int, x: np.ndarray) -> int:
    """Append x to the held aims (oldest first, at most aims.shape[0]); the new count."""
    rows = aims.shape[0]
    if n_aims < rows:
        row = n_aims
        n_aims += 1
    else:
        for r in range(rows - 1):
            for i in range(4):
                aims[r, i] = aims[r + 1, i]
        row = rows - 1
    for i in range(4):
        aims[row, i] = x[i]
    return n_aims


@njit(cache=True)
def capped_slip_angles(
    f: np.ndarray, fz: np.ndarray, mu: float, util_max: float, util_table: np.ndarray,
    g_table: np.ndarray, cs_per_fz: float, ca_per_fz: float,
) -> np.ndarray:
    """``Actuation.slip_angles`` with the default inverse table: each wheel's force capped
    at util_max mu Fz (same direction), then the inverse brush table's slip angle."""
    c = util_max * mu
    fx = np.empty(4)
    fy = np.empty(4)
    cap = np.empty(4)
    mag = np.empty(4)
    over = False
    for i in range(4):
        fx[i] = f[2 * i]
        fy[i] = f[2 * i + 1]
        z = fz[i]
        cap[i] = c * (z if not (z < 0.0) else 0.0)
        mag[i] = math.hypot(fx[i], fy[i])
        if mag[i] > cap[i]:
            over = True
    if over:
        for i in range(4):
            if mag[i] > cap[i]:
                m = mag[i]
                k = cap[i] / (m if not (m < 1e-12) else 1e-12)
                fx[i] = fx[i] * k
                fy[i] = fy[i] * k
    return _slip_kernel(fx, fy, fz, mu, util_table, g_table, cs_per_fz, ca_per_fz)[1]


@njit(cache=True)
def _steer_targets(alpha: np.ndarray, vx: float, vy: float, yaw_rate: float,
                   travel: np.ndarray, cfg: np.ndarray, icfg: np.ndarray, state: np.ndarray,
                   flags: np.ndarray, road: np.ndarray, act: np.ndarray) -> None:
    """``ActuationReference.steer_targets``: eq. (35) road-wheel targets, the actuator
    angles (less the predicted bump steer with "ff"), the wheel-centre speeds."""
    v_min = cfg[P_V_MIN]
    v = vx if vx > v_min else v_min
    for i in range(4):
        x = cfg[P_X + i]
        y = cfg[P_Y + i]
        road[i] = math.atan2(vy + x * yaw_rate, v - y * yaw_rate) - alpha[i]
        state[S_WHEEL_VX, i] = (py_hypot(vx - y * yaw_rate, vy + x * yaw_rate)
                                * math.cos(alpha[i]))
        if icfg[I_FF] != 0:
            act[i] = road[i] - cfg[P_BUMP + i] * travel[i]
        else:
            act[i] = road[i]
    flags[F_WHEEL_VX] = 1


@njit(cache=True)
def _limit_slip(torque: np.ndarray, ws: np.ndarray, cfg: np.ndarray, state: np.ndarray,
                flags: np.ndarray) -> None:
    """``ActuationReference.limit_slip`` on torque, in place."""
    gain = cfg[P_SLIP_GAIN]
    if flags[F_WHEEL_VX] == 0 or gain <= 0.0:
        return
    r = cfg[P_RADIUS]
    for i in range(4):
        v = state[S_WHEEL_VX, i]
        if v < cfg[P_V_MIN]:
            continue
        w = ws[i]
        w_hi = v * (1.0 + cfg[P_KAPPA_DRIVE_MAX]) / r
        w_lo = v * (1.0 + cfg[P_KAPPA_BRAKE_MIN]) / r
        if w > w_hi and torque[i] > 0.0:
            t = torque[i] - gain * (w - w_hi)
            torque[i] = t if t > 0.0 else 0.0  # max(0.0, t)
        elif w < w_lo and torque[i] < 0.0:
            t = torque[i] + gain * (w_lo - w)
            torque[i] = t if t < 0.0 else 0.0  # min(0.0, t)


@njit(cache=True)
def _split(target: np.ndarray, c: float, lag_a: float, lag_b: float, regen: np.ndarray,
           use_regen: bool, state: np.ndarray, row: int, started: bool, out: np.ndarray
           ) -> None:
    """``ActuationReference.split_lead_target`` (lag a) and ``split_torque_target`` (with
    use_regen: lag b where the target is beyond -regen): state rows row, row + 1 are
    [slow part r_s, the declared lag's response q to the rest], started at (target, 0)
    unless ``started``. out may be target."""
    for i in range(4):
        t = target[i]
        if not started:
            state[row, i] = t
            state[row + 1, i] = 0.0
        a = lag_b if (use_regen and t < -regen[i]) else lag_a
        rs = c * state[row, i] + (1.0 - c) * t
        q = a * state[row + 1, i] + (1.0 - a) * (t - rs)
        state[row, i] = rs
        state[row + 1, i] = q
        out[i] = rs + q


@njit(cache=True)
def _predict_steer(s_o: float, s_cmd: float, lag: float, rs: float) -> float:
    nxt = s_cmd + (s_o - s_cmd) * lag
    return s_o + _clip(nxt - s_o, -rs, rs)


@njit(cache=True)
def _predict_torque(t_o: float, t_cmd: float, r_i: float, lag_drive: float,
                    lag_brake: float, rt: float) -> float:
    motor_o = t_o if t_o > -r_i else -r_i
    brake_o = t_o - motor_o
    motor_t = t_cmd if t_cmd > -r_i else -r_i
    brake_t = t_cmd - motor_t
    motor = motor_t + (motor_o - motor_t) * lag_drive
    brake = brake_t + (brake_o - brake_t) * lag_brake
    return t_o + _clip(motor + brake - t_o, -rt, rt)


@njit(cache=True)
def _policy(x: float, target: float, prev: float, r_i: float, torque: bool,
            params: np.ndarray) -> float:
    """One period of this layer's command rule from model state x (``*_policy``)."""
    if torque:
        rt = params[1]
        t = _clip(target, x - rt, x + rt)
        motor_o = x if x > -r_i else -r_i
        brake_o = x - motor_o
        if t < -r_i:
            u = -r_i + ((t + r_i - brake_o) * params[7] + brake_o)
        else:
            u = (t - motor_o) * params[6] + motor_o
        return _clip(u, prev - params[3], prev + params[3])
    rs = params[2]
    u = (_clip(target, x - rs, x + rs) - x) * params[5] + x
    return _clip(u, prev - params[4], prev + params[4])


@njit(cache=True)
def _predict(x: float, u: float, r_i: float, torque: bool, params: np.ndarray) -> float:
    if torque:
        return _predict_torque(x, u, r_i, params[11], params[12], params[1])
    return _predict_steer(x, u, params[13], params[2])


@njit(cache=True)
def _aim_prediction(aims: np.ndarray, n_aims: int, i: int, quadratic: bool
                    ) -> tuple[float, float, float]:
    """``ActuationReference.aim_prediction``: wheel i's target now, rate and
    acceleration per period from the n_aims held aims (the newest and the mean rate, or
    the least-squares quadratic in orthogonal polynomials)."""
    m = n_aims
    if not quadratic or m < 3:
        k = m - 1
        v = (aims[k, i] - aims[0, i]) / k if k > 0 else 0.0
        return aims[k, i], v, 0.0
    c = 0.5 * (m - 1)
    s2 = 0.0
    sy0 = 0.0
    sy1 = 0.0
    for k in range(m):
        z = k - c
        y = aims[k, i]
        s2 = s2 + z * z
        sy0 = sy0 + y
        sy1 = sy1 + z * y
    q = s2 / m
    sp2 = 0.0
    sy2 = 0.0
    for k in range(m):
        z = k - c
        p2 = z * z - q
        sp2 = sp2 + p2 * p2
        sy2 = sy2 + p2 * aims[k, i]
    b0 = sy0 / m
    b1 = sy1 / s2
    b2 = sy2 / sp2
    return b0 + b1 * c + b2 * (c * c - q), b1 + 2.0 * b2 * c, 2.0 * b2


@njit(cache=True)
def _horizon_cost(u0: float, x0: float, t0: float, v: float, a: float, n: int, r_i: float,
                  torque: bool, params: np.ndarray) -> float:
    """``ActuationReference.steer_horizon_cost`` / ``torque_horizon_cost``."""
    x = _predict(x0, u0, r_i, torque, params)
    e = x - t0
    cost = e * e
    prev = u0
    for j in range(1, n):
        t = t0 + j * v
        if a != 0.0:
            t = t + 0.5 * j * j * a
        u = _policy(x, t, prev, r_i, torque, params)
        x = _predict(x, u, r_i, torque, params)
        e = x - t
        cost = cost + e * e
        prev = u
    return cost


@njit(cache=True)
def _keeps_direction(u: float, prev: float, step: float, x0: float, aims: np.ndarray,
                     n_aims: int, horizon: int, r_i: float, torque: bool, i: int,
                     quadratic: bool, tol: float, params: np.ndarray) -> bool:
    """The reversal rule: hold prev instead of u when u turns the command back against
    its last step and turning back does not bring the declared model closer to the
    target (extrapolated from the held aims, ``_aim_prediction``) over ``horizon``
    periods by more than the tolerance tol in the mean square
    (``ActuationReference.keeps_direction``)."""
    if not ((u - prev) * step < 0.0):
        return False
    t0, v, a = _aim_prediction(aims, n_aims, i, quadratic)
    turn = _horizon_cost(u, x0, t0, v, a, horizon, r_i, torque, params)
    hold = _horizon_cost(prev, x0, t0, v, a, horizon, r_i, torque, params)
    return not turn + horizon * (tol * tol) < hold


@njit(cache=True)
def _reversal_tolerances(f: np.ndarray, fz: np.ndarray, mu: float, cfg: np.ndarray,
                         state: np.ndarray) -> None:
    """``ActuationReference.reversal_tolerances`` into state[S_REV_TOL_S]."""
    eps = cfg[P_REV_FORCE]
    for i in range(4):
        if not (eps > 0.0):
            state[S_REV_TOL_S, i] = 0.0
            continue
        z = fz[i] if fz[i] > 1.0 else 1.0
        u = py_hypot(f[2 * i], f[2 * i + 1]) / (mu * z) if mu > 0.0 else 0.0
        if not (u < cfg[P_UTIL_MAX]):
            u = cfg[P_UTIL_MAX]
        state[S_REV_TOL_S, i] = eps / (cfg[P_CA_PER_FZ] * z * (1.0 - u) ** (2.0 / 3.0))


@njit(cache=True)
def actuation_reversal_tolerances(f: np.ndarray, fz: np.ndarray, mu: float,
                                  cfg: np.ndarray, state: np.ndarray) -> None:
    """The reversal rule's steering tolerances of this period's allocation (state row)."""
    _reversal_tolerances(f, fz, mu, cfg, state)


@njit(cache=True)
def _commands(torque: np.ndarray, steer: np.ndarray, t_meas: np.ndarray,
              s_meas: np.ndarray, ws: np.ndarray, has_ws: bool, last_t: np.ndarray,
              last_s: np.ndarray, has_last: bool, cfg: np.ndarray, icfg: np.ndarray,
              state: np.ndarray, flags: np.ndarray, hist_s: np.ndarray, hist_t: np.ndarray,
              aims_t: np.ndarray, aims_s: np.ndarray, tq_out: np.ndarray,
              st_out: np.ndarray) -> None:
    """``ActuationReference.commands``: the slip limiter on torque (in place), then with
    compensation the observer update, the steering and torque target splits and
    averages, eq. (24) with the actuator-rate and limiter-window clips and the reversal
    rule. torque and steer may be overwritten."""
    if has_ws:
        _limit_slip(torque, ws, cfg, state, flags)
    if icfg[I_COMPENSATE] == 0:
        for i in range(4):
            tq_out[i] = torque[i]
            st_out[i] = steer[i]
        return
    k = cfg[P_OBSERVER_GAIN]
    for i in range(4):
        if flags[F_EST] == 0:
            state[S_EST_T, i] = t_meas[i]
            state[S_EST_S, i] = s_meas[i]
        else:
            state[S_EST_T, i] = state[S_EST_T, i] + k * (t_meas[i] - state[S_EST_T, i])
            state[S_EST_S, i] = state[S_EST_S, i] + k * (s_meas[i] - state[S_EST_S, i])
    flags[F_EST] = 1
    if icfg[I_SPLIT_STEER] != 0:
        _split(steer, cfg[P_SPLIT_STEER], cfg[P_LAG_STEER], 0.0, steer, False, state,
               S_SPLIT_S, flags[F_SPLIT_S] != 0, steer)
        flags[F_SPLIT_S] = 1
    if icfg[I_AVERAGE_STEER] != 0:
        flags[F_HIST_S] = _held_mean(hist_s, flags[F_HIST_S], steer, steer)
    regen = state[S_REGEN]
    for i in range(4):
        w = ws[i] if has_ws else 1e6
        regen[i] = _regen_capacity(w, cfg[P_RADIUS], cfg[P_REGEN_FADE], cfg[P_REGEN_LIMIT])
    if icfg[I_SPLIT_TORQUE] != 0:
        _split(torque, cfg[P_SPLIT_TORQUE], cfg[P_LAG_DRIVE], cfg[P_LAG_BRAKE], regen, True,
               state, S_SPLIT_T, flags[F_SPLIT_T] != 0, torque)
        flags[F_SPLIT_T] = 1
    if icfg[I_AVERAGE_TORQUE] != 0:
        flags[F_HIST_T] = _held_mean(hist_t, flags[F_HIST_T], torque, torque)
    nt = icfg[I_REVERSAL_TORQUE]
    ns = icfg[I_REVERSAL_STEER]
    if nt > 0:
        flags[F_AIMS_T] = _push_aims(aims_t, flags[F_AIMS_T], torque)
    if ns > 0:
        flags[F_AIMS_S] = _push_aims(aims_s, flags[F_AIMS_S], steer)
    rt = cfg[P_ACT_RATE_TORQUE]
    rs = cfg[P_ACT_RATE_STEER]
    lt = cfg[P_LIM_RATE_TORQUE]
    ls = cfg[P_LIM_RATE_STEER]
    g_steer = cfg[P_GAIN_STEER]
    g_drive = cfg[P_GAIN_DRIVE]
    g_brake = cfg[P_GAIN_BRAKE]
    for i in range(4):
        r_i = regen[i]
        t_o = state[S_EST_T, i]
        target = _clip(torque[i], t_o - rt, t_o + rt)
        motor_o = t_o if t_o > -r_i else -r_i
        brake_o = t_o - motor_o
        if target < -r_i:
            u = -r_i + ((target + r_i - brake_o) * g_brake + brake_o)
        else:
            u = (target - motor_o) * g_drive + motor_o
        if has_last:
            prev = last_t[i]
            u = _clip(u, prev - lt, prev + lt)
            if nt > 0 and _keeps_direction(u, prev, state[S_STEP_T, i], t_o, aims_t,
                                           flags[F_AIMS_T], nt, r_i, True, i,
                                           icfg[I_QUADRATIC_TORQUE] != 0,
                                           cfg[P_REV_FORCE] * cfg[P_RADIUS], cfg):
                u = prev
        tq_out[i] = u
        s_o = state[S_EST_S, i]
        target = _clip(steer[i], s_o - rs, s_o + rs)
        u = (target - s_o) * g_steer + s_o
        if has_last:
            prev = last_s[i]
            u = _clip(u, prev - ls, prev + ls)
            if ns > 0 and _keeps_direction(u, prev, state[S_STEP_S, i], s_o, aims_s,
                                           flags[F_AIMS_S], ns, 0.0, False, i,
                                           icfg[I_QUADRATIC_STEER] != 0,
                                           state[S_REV_TOL_S, i], cfg):
                u = prev
        st_out[i] = u


@njit(cache=True)
def actuation_commands(
    torque: np.ndarray, steer: np.ndarray, t_meas: np.ndarray, s_meas: np.ndarray,
    ws: np.ndarray, has_ws: bool, last_t: np.ndarray, last_s: np.ndarray, has_last: bool,
    cfg: np.ndarray, icfg: np.ndarray, state: np.ndarray, flags: np.ndarray,
    hist_s: np.ndarray, hist_t: np.ndarray, aims_t: np.ndarray, aims_s: np.ndarray,
    out: np.ndarray,
) -> None:
    """``ActuationReference.commands`` into out (2, 4) [torque, steering] (the inputs are
    left as they are)."""
    tq = torque.copy()
    st = steer.copy()
    _commands(tq, st, t_meas, s_meas, ws, has_ws, last_t, last_s, has_last, cfg, icfg,
              state, flags, hist_s, hist_t, aims_t, aims_s, out[0], out[1])


@njit(cache=True)
def actuation_steer_targets(alpha: np.ndarray, vx: float, vy: float, yaw_rate: float,
                            travel: np.ndarray, cfg: np.ndarray, icfg: np.ndarray,
                            state: np.ndarray, flags: np.ndarray, out: np.ndarray) -> None:
    """``ActuationReference.steer_targets`` into out (2, 4) [road-wheel, actuator]."""
    _steer_targets(alpha, vx, vy, yaw_rate, travel, cfg, icfg, state, flags, out[0], out[1])


@njit(cache=True)
def actuation_step(
    f: np.ndarray, a_plan: float, fz: np.ndarray, mu: float, vx: float, vy: float,
    yaw_rate: float, travel: np.ndarray, t_meas: np.ndarray, s_meas: np.ndarray,
    ws: np.ndarray, has_ws: bool, last_t: np.ndarray, last_s: np.ndarray, has_last: bool,
    cfg: np.ndarray, icfg: np.ndarray, util_table: np.ndarray, g_table: np.ndarray,
    state: np.ndarray, flags: np.ndarray, hist_s: np.ndarray, hist_t: np.ndarray,
    aims_t: np.ndarray, aims_s: np.ndarray, out: np.ndarray,
) -> int:
    """``ActuationReference.step`` with the default inverse table, one period of the
    lower layer: out (4, 4) rows [torque command, steering command, road-wheel targets,
    slip angles]; returns the status bits (``STATUS_*``)."""
    status = 0
    alpha = out[3]
    a = capped_slip_angles(f, fz, mu, cfg[P_UTIL_MAX], util_table, g_table,
                           cfg[P_CS_PER_FZ], cfg[P_CA_PER_FZ])
    for i in range(4):
        if math.isfinite(a[i]):
            alpha[i] = a[i]
        else:
            alpha[i] = 0.0
            status |= STATUS_ALPHA_ZEROED
    torque = np.empty(4)
    steer = np.empty(4)
    r = cfg[P_RADIUS]
    spin = cfg[P_IW_OVER_R] * a_plan
    for i in range(4):
        torque[i] = f[2 * i] * r + spin
    _reversal_tolerances(f, fz, mu, cfg, state)
    _steer_targets(alpha, vx, vy, yaw_rate, travel, cfg, icfg, state, flags, out[2], steer)
    _commands(torque, steer, t_meas, s_meas, ws, has_ws, last_t, last_s, has_last, cfg,
              icfg, state, flags, hist_s, hist_t, aims_t, aims_s, out[0], out[1])
    for i in range(4):
        if not (math.isfinite(out[0, i]) and math.isfinite(out[1, i])):
            status |= STATUS_NONFINITE_COMMAND
    return status


@njit(cache=True)
def actuation_commit(torque: np.ndarray, steer: np.ndarray, cfg: np.ndarray,
                     state: np.ndarray, flags: np.ndarray) -> None:
    """``ActuationReference.commit``: the last committed commands and their steps, and
    the declared actuator model advanced one period at the limited commands."""
    for i in range(4):
        if flags[F_CMD] != 0:
            state[S_STEP_T, i] = torque[i] - state[S_CMD_T, i]
            state[S_STEP_S, i] = steer[i] - state[S_CMD_S, i]
        state[S_CMD_T, i] = torque[i]
        state[S_CMD_S, i] = steer[i]
    flags[F_CMD] = 1
    if flags[F_EST] == 0:
        return
    rt = cfg[P_ACT_RATE_TORQUE]
    rs = cfg[P_ACT_RATE_STEER]
    for i in range(4):
        state[S_EST_T, i] = _predict_torque(state[S_EST_T, i], torque[i], state[S_REGEN, i],
                                            cfg[P_LAG_DRIVE], cfg[P_LAG_BRAKE], rt)
        state[S_EST_S, i] = _predict_steer(state[S_EST_S, i], steer[i], cfg[P_LAG_STEER], rs)
