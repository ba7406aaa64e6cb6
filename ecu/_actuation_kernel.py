"""Compiled (numba) eq. (24) step of ``ecu.actuation.Actuation`` (cached on disk).

The same arithmetic, in the same order, as the readable methods of ``Actuation``
(``commands_reference``, ``commit_reference`` and the helpers they call), on the
actuator model's state held in small float64 arrays; the test suite checks them equal.

params (14,): [observer_gain, act_rate_torque, act_rate_steer, lim_rate_torque,
lim_rate_steer, gain_steer, gain_drive, gain_brake, wheel_radius_m, regen_fade_mps,
regen_limit_nm, lag_drive, lag_brake, lag_steer].
state: est (2, 4) torque and steering estimates, regen (4,) motor braking capacity,
flags (3,) int64 [estimates initialised, steering targets held, torque targets held],
hist_s / hist_t (taps, 4) the held steering / torque targets.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .tire import _slip_kernel


@njit(cache=True)
def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


@njit(cache=True)
def _regen_capacity(ws: float, radius: float, fade_mps: float, limit_nm: float) -> float:
    surf = abs(ws) * radius
    fade = surf / fade_mps if fade_mps > 0.0 else 1.0
    return limit_nm * (fade if fade < 1.0 else 1.0)


@njit(cache=True)
def _held_mean(hist: np.ndarray, n: int, x: np.ndarray, out: np.ndarray) -> int:
    """Append x to the held targets (oldest first, at most hist.shape[0]), write their mean
    to out (summed from 0 oldest first, as Python's ``sum``); returns the new count."""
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
def actuator_commands(
    torque: np.ndarray, steer: np.ndarray, t_meas: np.ndarray, s_meas: np.ndarray,
    ws: np.ndarray, last_t: np.ndarray, last_s: np.ndarray, has_last: bool,
    average_steer: bool, average_torque: bool, params: np.ndarray, est: np.ndarray,
    regen: np.ndarray, flags: np.ndarray, hist_s: np.ndarray, hist_t: np.ndarray,
    tq_out: np.ndarray, st_out: np.ndarray,
) -> None:
    """Observer update, the optional target averages, eq. (24) with the actuator-rate and
    limiter-window clips: the compensating branch of ``Actuation.commands``.
    flags (3,): [estimates initialised, steering targets held, torque targets held]."""
    k = params[0]
    rt = params[1]
    rs = params[2]
    lt = params[3]
    ls = params[4]
    g_steer = params[5]
    g_drive = params[6]
    g_brake = params[7]
    for i in range(4):
        if flags[0] == 0:
            est[0, i] = t_meas[i]
            est[1, i] = s_meas[i]
        else:
            est[0, i] = est[0, i] + k * (t_meas[i] - est[0, i])
            est[1, i] = est[1, i] + k * (s_meas[i] - est[1, i])
    flags[0] = 1
    target_s = np.empty(4)
    target_t = np.empty(4)
    if average_steer:
        flags[1] = _held_mean(hist_s, flags[1], steer, target_s)
    else:
        for i in range(4):
            target_s[i] = steer[i]
    if average_torque:
        flags[2] = _held_mean(hist_t, flags[2], torque, target_t)
    else:
        for i in range(4):
            target_t[i] = torque[i]
    for i in range(4):
        r_i = _regen_capacity(ws[i], params[8], params[9], params[10])
        regen[i] = r_i
        t_o = est[0, i]
        target = _clip(target_t[i], t_o - rt, t_o + rt)
        motor_o = t_o if t_o > -r_i else -r_i
        brake_o = t_o - motor_o
        if target < -r_i:
            u = -r_i + ((target + r_i - brake_o) * g_brake + brake_o)
        else:
            u = (target - motor_o) * g_drive + motor_o
        if has_last:
            prev = last_t[i]
            u = _clip(u, prev - lt, prev + lt)
        tq_out[i] = u
        s_o = est[1, i]
        target = _clip(target_s[i], s_o - rs, s_o + rs)
        u = (target - s_o) * g_steer + s_o
        if has_last:
            prev = last_s[i]
            u = _clip(u, prev - ls, prev + ls)
        st_out[i] = u


@njit(cache=True)
def actuator_commit(
    torque: np.ndarray, steer: np.ndarray, params: np.ndarray, est: np.ndarray,
    regen: np.ndarray, flags: np.ndarray,
) -> None:
    """The declared actuator model advanced one period at the limited commands
    (``Actuation.commit``: ``predict_torque`` and ``predict_steer`` per wheel)."""
    if flags[0] == 0:
        return
    rt = params[1]
    rs = params[2]
    lag_drive = params[11]
    lag_brake = params[12]
    lag_steer = params[13]
    for i in range(4):
        t_o = est[0, i]
        r_i = regen[i]
        t_cmd = torque[i]
        motor_o = t_o if t_o > -r_i else -r_i
        brake_o = t_o - motor_o
        motor_t = t_cmd if t_cmd > -r_i else -r_i
        brake_t = t_cmd - motor_t
        motor = motor_t + (motor_o - motor_t) * lag_drive
        brake = brake_t + (brake_o - brake_t) * lag_brake
        est[0, i] = t_o + _clip(motor + brake - t_o, -rt, rt)
        s_o = est[1, i]
        s_cmd = steer[i]
        nxt = s_cmd + (s_o - s_cmd) * lag_steer
        est[1, i] = s_o + _clip(nxt - s_o, -rs, rs)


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
def split_lead_target(target: np.ndarray, c: float, a: float, state: np.ndarray,
                      started: bool, out: np.ndarray) -> None:
    """``ActuationReference.split_lead_target``: state (4, 2) [slow part r_s, the declared
    lag's response q to the rest] per wheel, started at (target, 0) unless ``started``."""
    for i in range(4):
        if not started:
            state[i, 0] = target[i]
            state[i, 1] = 0.0
        rs = c * state[i, 0] + (1.0 - c) * target[i]
        q = a * state[i, 1] + (1.0 - a) * (target[i] - rs)
        state[i, 0] = rs
        state[i, 1] = q
        out[i] = rs + q


@njit(cache=True)
def split_torque_target(target: np.ndarray, c: float, lag_drive: float, lag_brake: float,
                        regen: np.ndarray, state: np.ndarray, started: bool,
                        out: np.ndarray) -> None:
    """``ActuationReference.split_torque_target``: ``split_lead_target`` with the lag of the
    motor, or of the friction brake where the target is beyond -regen."""
    for i in range(4):
        if not started:
            state[i, 0] = target[i]
            state[i, 1] = 0.0
        a = lag_brake if target[i] < -regen[i] else lag_drive
        rs = c * state[i, 0] + (1.0 - c) * target[i]
        q = a * state[i, 1] + (1.0 - a) * (target[i] - rs)
        state[i, 0] = rs
        state[i, 1] = q
        out[i] = rs + q


@njit(cache=True)
def held_aims(hist: np.ndarray, n: int, x: np.ndarray, average: bool,
              aims: np.ndarray, n_aims: int) -> int:
    """Append this period's eq. (24) targets (the mean of the held targets when averaging,
    else x) to ``aims`` (oldest first, at most aims.shape[0]); returns the new count."""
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
        if average:
            acc = 0.0
            for r in range(n):
                acc = acc + hist[r, i]
            aims[row, i] = acc / n
        else:
            aims[row, i] = x[i]
    return n_aims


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
def _horizon_cost(u0: float, x0: float, t0: float, v: float, n: int, r_i: float,
                  torque: bool, params: np.ndarray) -> float:
    """``ActuationReference.steer_horizon_cost`` / ``torque_horizon_cost``."""
    x = _predict(x0, u0, r_i, torque, params)
    e = x - t0
    cost = e * e
    prev = u0
    for j in range(1, n):
        t = t0 + j * v
        u = _policy(x, t, prev, r_i, torque, params)
        x = _predict(x, u, r_i, torque, params)
        e = x - t
        cost = cost + e * e
        prev = u
    return cost


@njit(cache=True)
def keep_directions(cmd: np.ndarray, last: np.ndarray, step: np.ndarray, est: np.ndarray,
                    aims: np.ndarray, n_aims: int, horizon: int, regen: np.ndarray,
                    torque: bool, params: np.ndarray) -> None:
    """The reversal rule of ``ActuationReference.commands`` on the limited commands cmd
    (in place): a command turning back against its last step is held at the last command
    unless turning back brings the declared model closer over ``horizon`` periods."""
    m = n_aims - 1
    for i in range(4):
        u = cmd[i]
        prev = last[i]
        if not ((u - prev) * step[i] < 0.0):
            continue
        aim = aims[m, i]
        v = (aims[m, i] - aims[0, i]) / m if m > 0 else 0.0
        turn = _horizon_cost(u, est[i], aim, v, horizon, regen[i], torque, params)
        hold = _horizon_cost(prev, est[i], aim, v, horizon, regen[i], torque, params)
        if not turn < hold:
            cmd[i] = prev
