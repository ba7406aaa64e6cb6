"""Compiled per-period helpers of ``Controller.step`` (numba, cached on disk).

Each kernel does what a readable Python/numpy form does (``ecu.inputs.Sanitiser``,
``ecu.estimation.SignalConditioner``, ``ecu.inputs.SlowSignals``, ``ecu.loads.estimate_loads``
with ``ecu.loads.LoadLowPass``, ``ecu.estimation.WheelSpeedObserver``; the test suite checks
them equal bit for bit), on preallocated float64 arrays, with the same operations in the same
order, without temporaries or per-element interpreter work.

The kernels of the input and load stages carry explicit signatures: they are compiled (or
loaded from the cache) once at import, and a call with any other argument type raises
TypeError instead of compiling a new version inside a control period. The callers catch it
and take their general path (the reference's conversions, then the same kernel).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ecu.calibration import G_MPS2

# --- input stage layout --------------------------------------------------------------------
# Scalars in the order of dbc.types.SENSOR_SCALAR_FIELDS, wheel arrays in the order of
# SENSOR_ARRAY_FIELDS. Indices of the conditioned scalars:
AX, AY, AZ, YAW_RATE, ROLL_RATE, PITCH_RATE, ROLL, PITCH, HEADING, VX, VY, X, Y = range(13)
N_SCALARS = 13
N_ARRAYS = 5
# params (float64): plausibility limits, then the conditioner's coefficients
P_LIM = 0  # 13 scalar limits: a scalar passes when -lim <= v <= lim
P_LO = 13  # 5 wheel-array lower bounds
P_HI = 18  # 5 wheel-array upper bounds
P_HALF_DT = 23  # 0.5 * period, the trapezoid of the complementary filters
P_A_HEADING = 24  # a = exp(-Ts / T) of each filter (ecu.estimation.smoothing_factor)
P_A_VELOCITY = 25
P_A_POSITION = 26
P_A_YAW_RATE = 27
P_A_ACCEL = 28
P_A_AZ_DC = 29
P_AZ_DC_ON = 30  # 1.0: the a_z DC blocker is enabled
N_PARAMS = 31
# state (float64): the held frame, then the conditioner's memories
S_HELD = 0  # 13 held scalars (the last good value of each)
S_HELD_ARRAYS = 13  # 5 x 4 held wheel arrays
S_STARTED = 33  # 1.0 once the conditioner has seen a frame
S_EST = 34  # complementary estimates: heading, vx, vy, x, y
S_RATE = 39  # the rates they were last propagated with
S_LOWPASS = 44  # low-pass outputs: yaw rate, ax, ay, az
S_DC_LEVEL = 48  # the a_z DC blocker's level
N_STATE = 49
# ints (int64): per wheel array the slow-signal cycle n (1: not slow), then the held count
I_SLOW_N = 0
I_COUNT = 5
N_INTS = 10

_SCALAR_ARGS = ", ".join(["float64"] * N_SCALARS)
_ARRAY_ARGS = ", ".join(["float64[::1]"] * N_ARRAYS)
INPUT_STAGE_SIGNATURE = (
    f"int64({_SCALAR_ARGS}, {_ARRAY_ARGS}, float64[::1], float64[::1], float64[:, :, ::1], "
    "int64[::1], float64[::1], float64[:, ::1])"
)


@njit(cache=True)
def moving_mean(hist: np.ndarray, count: int, x: np.ndarray, out: np.ndarray) -> int:
    """Append x (4,) to the history (n, 4) holding ``count`` samples (oldest first; the
    oldest dropped when full) and write the mean of the held samples to out, summed
    oldest first. Returns the new count."""
    n = hist.shape[0]
    if count < n:
        row = count
        count += 1
    else:
        for r in range(n - 1):
            for i in range(4):
                hist[r, i] = hist[r + 1, i]
        row = n - 1
    for i in range(4):
        hist[row, i] = x[i]
    for i in range(4):
        acc = hist[0, i]
        for r in range(1, count):
            acc = acc + hist[r, i]
        out[i] = acc / count
    return count


@njit(cache=True)
def _wrap(angle: float) -> float:
    """ecu.estimation._wrap: Python's float modulo (the result takes the divisor's sign)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def _complementary(state: np.ndarray, k: int, y: float, rate: float, a: float, half_dt: float,
                   started: bool, angle: bool) -> float:
    """ecu.estimation.Complementary.__call__ on state[S_EST + k], state[S_RATE + k]."""
    if not started:
        state[S_EST + k] = y
        state[S_RATE + k] = rate
        return y
    pred = state[S_EST + k] + half_dt * (state[S_RATE + k] + rate)
    innov = y - pred
    if angle:
        innov = _wrap(innov)
    x = pred + (1.0 - a) * innov
    state[S_EST + k] = x
    state[S_RATE + k] = rate
    return x


@njit(cache=True)
def _lowpass(state: np.ndarray, k: int, u: float, a: float, started: bool) -> float:
    """ecu.estimation.LowPass.__call__ on state[S_LOWPASS + k]."""
    y = u if not started else a * state[S_LOWPASS + k] + (1.0 - a) * u
    state[S_LOWPASS + k] = y
    return y


@njit(INPUT_STAGE_SIGNATURE, cache=True)
def input_stage(
    ax: float, ay: float, az: float, yaw_rate: float, roll_rate: float, pitch_rate: float,
    roll: float, pitch: float, heading: float, vx: float, vy: float, x: float, y: float,
    wheel_speed: np.ndarray, steer: np.ndarray, travel: np.ndarray, torque: np.ndarray,
    load: np.ndarray,
    params: np.ndarray, state: np.ndarray, hist: np.ndarray, ints: np.ndarray,
    out_scalars: np.ndarray, out_arrays: np.ndarray,
) -> int:
    """Sanitise one frame into the held one, condition it and take the slow-signal means.

    Writes the conditioned scalars to out_scalars (13,) and the wheel arrays (the held
    ones, a moving mean for the slow ones) to out_arrays (5, 4). Returns the fault mask:
    bit i for scalar i, bit 13 + k for wheel array k (an array of another length than 4 is
    a fault as a whole; nothing of it is taken over)."""
    # sanitise: a plausible value is taken over, anything else keeps the held one
    raw = (ax, ay, az, yaw_rate, roll_rate, pitch_rate, roll, pitch, heading, vx, vy, x, y)
    mask = 0
    for i in range(N_SCALARS):
        v = raw[i]
        lim = params[P_LIM + i]
        if -lim <= v <= lim:  # False for NaN
            state[S_HELD + i] = v
        else:
            mask |= 1 << i
    arrays = (wheel_speed, steer, travel, torque, load)
    for k in range(N_ARRAYS):
        src = arrays[k]
        if src.shape[0] != 4:
            mask |= 1 << (N_SCALARS + k)
            continue
        lo, hi = params[P_LO + k], params[P_HI + k]
        base = S_HELD_ARRAYS + 4 * k
        for j in range(4):
            v = src[j]
            if lo <= v <= hi:
                state[base + j] = v
            else:
                mask |= 1 << (N_SCALARS + k)

    # condition the held frame (ecu.estimation.SignalConditioner.apply, same order)
    s = state
    started = s[S_STARTED] != 0.0
    half_dt = params[P_HALF_DT]
    a_vel, a_pos = params[P_A_VELOCITY], params[P_A_POSITION]
    r_raw = s[S_HELD + YAW_RATE]
    vx_in, vy_in = s[S_HELD + VX], s[S_HELD + VY]
    vx_prev = s[S_EST + 1] if started else vx_in
    vy_prev = s[S_EST + 2] if started else vy_in
    psi = _complementary(s, 0, s[S_HELD + HEADING], r_raw, params[P_A_HEADING], half_dt,
                         started, True)
    vx_f = _complementary(s, 1, vx_in, s[S_HELD + AX] + r_raw * vy_prev, a_vel, half_dt,
                          started, False)
    vy_f = _complementary(s, 2, vy_in, s[S_HELD + AY] - r_raw * vx_prev, a_vel, half_dt,
                          started, False)
    c, sn = math.cos(psi), math.sin(psi)
    x_f = _complementary(s, 3, s[S_HELD + X], vx_f * c - vy_f * sn, a_pos, half_dt, started,
                         False)
    y_f = _complementary(s, 4, s[S_HELD + Y], vx_f * sn + vy_f * c, a_pos, half_dt, started,
                         False)
    a_acc = params[P_A_ACCEL]
    az_in = s[S_HELD + AZ]
    if params[P_AZ_DC_ON] != 0.0:
        a_dc = params[P_A_AZ_DC]
        level = a_dc * s[S_DC_LEVEL] + (1.0 - a_dc) * az_in
        s[S_DC_LEVEL] = level
        az_in = az_in - level
    out_scalars[YAW_RATE] = _lowpass(s, 0, r_raw, params[P_A_YAW_RATE], started)
    out_scalars[AX] = _lowpass(s, 1, s[S_HELD + AX], a_acc, started)
    out_scalars[AY] = _lowpass(s, 2, s[S_HELD + AY], a_acc, started)
    out_scalars[AZ] = _lowpass(s, 3, az_in, a_acc, started)
    out_scalars[ROLL_RATE] = s[S_HELD + ROLL_RATE]
    out_scalars[PITCH_RATE] = s[S_HELD + PITCH_RATE]
    out_scalars[ROLL] = s[S_HELD + ROLL]
    out_scalars[PITCH] = s[S_HELD + PITCH]
    out_scalars[HEADING] = psi
    out_scalars[VX] = vx_f
    out_scalars[VY] = vy_f
    out_scalars[X] = x_f
    out_scalars[Y] = y_f
    s[S_STARTED] = 1.0

    # the wheel arrays: held as they are, or the moving mean of a slow one
    for k in range(N_ARRAYS):
        base = S_HELD_ARRAYS + 4 * k
        held = s[base:base + 4]
        n = ints[I_SLOW_N + k]
        if n > 1:
            ints[I_COUNT + k] = moving_mean(hist[k, :n], ints[I_COUNT + k], held,
                                            out_arrays[k])
        else:
            for j in range(4):
                out_arrays[k, j] = held[j]
    return mask


# --- load stage ----------------------------------------------------------------------------
LOAD_KINDS: dict[str, int] = {"ltrpz": 0, "ltxy": 1, "st": 2, "true": 3}
# params (float64) of the load estimators, read as ecu.loads reads the calibration
L_M, L_MS, L_L, L_A, L_B, L_H, L_TRACK, L_R, L_MU_AXLE = range(9)
L_HRC_F, L_HRC_R, L_K_ROLL_F, L_K_ROLL_R, L_FZ_MIN = range(9, 14)
L_STATIC = 14  # 4 static loads (eq. 16, clipped)
N_LOAD_PARAMS = 18

LOAD_STAGE_SIGNATURE = (
    "float64[::1](int64, float64[::1], float64, float64, float64, float64, float64[::1], "
    "float64[::1], float64[::1], boolean, float64)"
)


@njit(cache=True)
def _clip(v: float, lo: float) -> float:
    return v if v > lo else lo


@njit(LOAD_STAGE_SIGNATURE, cache=True)
def load_stage(
    kind: int, p: np.ndarray, ax: float, ay: float, az: float, pitch: float,
    travel: np.ndarray, wheel_load: np.ndarray, y_prev: np.ndarray, started: bool, beta: float,
) -> np.ndarray:
    """The wheel loads of one estimator (ecu.loads.estimate_loads, roll from the jounce)
    through the first-order low-pass y + beta (x - y) (ecu.loads.LoadLowPass). Returns a
    new (4,) array, which is also the filter's next state."""
    if travel.shape[0] != 4 or wheel_load.shape[0] != 4 or y_prev.shape[0] != 4:
        raise ValueError("load_stage takes (4,) wheel arrays")
    lo = p[L_FZ_MIN]
    fz = np.empty(4)
    if kind == 0:  # LTRPZ, eq. (18)
        m, ms, L = p[L_M], p[L_MS], p[L_L]
        a, b, h, B, r = p[L_A], p[L_B], p[L_H], p[L_TRACK], p[L_R]
        mu_axle = p[L_MU_AXLE]
        roll_front = (travel[1] - travel[0]) / B
        roll_rear = (travel[3] - travel[2]) / B
        c = math.cos(pitch)
        ax_h = ms * c * ax * h - ms * G_MPS2 * h * math.sin(pitch) + 2.0 * mu_axle * ax * r
        front = (m * b * G_MPS2 + ms * c * b * az - ax_h) / (2.0 * L)
        rear = (m * a * G_MPS2 + ms * c * a * az + ax_h) / (2.0 * L)
        d_front = (
            ms * ay * b * p[L_HRC_F] / L + mu_axle * ay * r + p[L_K_ROLL_F] * roll_front
        ) / B
        d_rear = (
            ms * ay * a * p[L_HRC_R] / L + mu_axle * ay * r + p[L_K_ROLL_R] * roll_rear
        ) / B
        fz[0] = _clip(front - d_front, lo)
        fz[1] = _clip(front + d_front, lo)
        fz[2] = _clip(rear - d_rear, lo)
        fz[3] = _clip(rear + d_rear, lo)
    elif kind == 1:  # LTXY, eq. (17)
        m, L, a, b, h, B = p[L_M], p[L_L], p[L_A], p[L_B], p[L_H], p[L_TRACK]
        kf = m * b / (2.0 * L)
        kr = m * a / (2.0 * L)
        lat = 2.0 * ay * h / B
        fz[0] = _clip(kf * (G_MPS2 - ax * h / b - lat), lo)
        fz[1] = _clip(kf * (G_MPS2 - ax * h / b + lat), lo)
        fz[2] = _clip(kr * (G_MPS2 + ax * h / a - lat), lo)
        fz[3] = _clip(kr * (G_MPS2 + ax * h / a + lat), lo)
    elif kind == 2:  # ST, eq. (16)
        for i in range(4):
            fz[i] = p[L_STATIC + i]
    else:  # the transducers' loads
        for i in range(4):
            fz[i] = _clip(wheel_load[i], lo)
    if started and beta < 1.0:
        for i in range(4):
            fz[i] = y_prev[i] + beta * (fz[i] - y_prev[i])
    return fz


# --- allocation inputs ---------------------------------------------------------------------
@njit(cache=True)
def wheel_inputs(
    steer: np.ndarray, bump: np.ndarray, travel: np.ndarray, torque: np.ndarray, ax: float,
    iw_over_r: float, inv_r: float, feed_forward: bool, window: np.ndarray,
    steer_now: np.ndarray, steer_window: np.ndarray, fx_now: np.ndarray,
) -> None:
    """The allocation's wheel inputs: steer_now = steer (+ bump * travel with the bump-steer
    feed-forward), the steering window's angle in the same road-wheel terms,
    steer_window = steer_now + (window - steer), and the quasi-static tire force
    fx_now = (torque - I_w/r a_x) / r."""
    spin = iw_over_r * ax
    for i in range(4):
        if feed_forward:
            steer_now[i] = steer[i] + bump[i] * travel[i]
        else:
            steer_now[i] = steer[i]
        steer_window[i] = steer_now[i] + (window[i] - steer[i])
        fx_now[i] = (torque[i] - spin) * inv_r


# state of the wheel-speed observer: started flag, omega (4), last wheel accelerations (4)
W_STARTED, W_OMEGA, W_RATE = 0, 1, 5
N_WHEEL_STATE = 9


@njit("none(float64[::1], float64[::1], float64[::1], float64, float64, float64, float64, "
      "float64[::1], float64[::1])", cache=True)
def wheel_speed_observer(
    encoder: np.ndarray, torque: np.ndarray, fx_now: np.ndarray, radius: float,
    inertia: float, half_dt: float, gain: float, state: np.ndarray, out: np.ndarray,
) -> None:
    """ecu.estimation.WheelSpeedObserver on the wheel accelerations (T - r Fx_hat) / I_w:
    the estimate to out (4,), the memories in state."""
    started = state[W_STARTED] != 0.0
    for w in range(4):
        rate = (torque[w] - radius * fx_now[w]) / inertia
        if started:
            pred = state[W_OMEGA + w] + half_dt * (state[W_RATE + w] + rate)
            out[w] = pred + gain * (encoder[w] - pred)
        else:
            out[w] = encoder[w]
        state[W_OMEGA + w] = out[w]
        state[W_RATE + w] = rate
    state[W_STARTED] = 1.0
