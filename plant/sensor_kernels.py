"""The realistic sensors' per-sample arithmetic, compiled, beside its readable numpy form.

The analogue channels' measurement (``_analogue``, with ``_analogue_reference`` its numpy
form and oracle), the four wheel-speed sensors and their evaluation over one window
(``_encoder_step``; ``SensorModel._wheel_speeds_reference`` is its Python form) and both in
one call for the flat-vector path (``_measure_step``). Kept apart from ``plant.sensors`` so
the model class reads as the error model, and the kernels as what the loop runs; the
channel layout of the flat vectors lives here because the kernels index it as constants.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dbc.types import sensor_channel

GRAVITY_MPS2 = 9.81

#: Order of the channels in the model's flat vectors (per-wheel fields take 4 slots).
_SCALARS = ("ax_mps2", "ay_mps2", "az_mps2", "yaw_rate_rad_s", "roll_rate_rad_s",
            "pitch_rate_rad_s", "roll_rad", "pitch_rad", "heading_rad", "vx_mps", "vy_mps",
            "x_m", "y_m")
_ARRAYS = ("susp_travel_m", "steer_rad", "torque_nm", "wheel_load_n")
_N = len(_SCALARS) + 4 * len(_ARRAYS)
_I_ROLL, _I_PITCH = _SCALARS.index("roll_rad"), _SCALARS.index("pitch_rad")
_I_AX, _I_AY = _SCALARS.index("ax_mps2"), _SCALARS.index("ay_mps2")
_I_HEADING = _SCALARS.index("heading_rad")
_I_VX, _I_VY = _SCALARS.index("vx_mps"), _SCALARS.index("vy_mps")


# where the model's channels (_SCALARS, _ARRAYS) and the wheel speeds sit in the flat
# Sensors vector of dbc.types
_MODEL_CHANNELS = np.array(
    [sensor_channel(f) for f in _SCALARS] + [sensor_channel(f, w) for f in _ARRAYS
                                             for w in range(4)], dtype=np.int64)
_WHEEL_SPEED = slice(sensor_channel("wheel_speed_rad_s", 0),
                     sensor_channel("wheel_speed_rad_s", 3) + 1)
_NORMALS_PER_BLOCK = 128  # measurements' worth of normals drawn at once


def _analogue_reference(y_true: np.ndarray, n: np.ndarray, bias: np.ndarray,
                        drift: np.ndarray, phi: np.ndarray, q: np.ndarray, white: np.ndarray,
                        quantised: np.ndarray, res_safe: np.ndarray,
                        advance: bool) -> np.ndarray:
    """The analogue channels' measurement (module docstring), in numpy: the readable form
    and the oracle of ``_analogue``. ``n`` holds the drift normals, then the white ones;
    ``drift`` is advanced in place when ``advance``."""
    if advance:
        drift[:] = phi * drift + q * n[:_N]
    err = bias + drift + white * n[_N:]
    err[_I_AX] += GRAVITY_MPS2 * err[_I_PITCH]
    err[_I_AY] -= GRAVITY_MPS2 * err[_I_ROLL]
    e_h = err[_I_HEADING]
    err[_I_VX] += e_h * y_true[_I_VY]
    err[_I_VY] -= e_h * y_true[_I_VX]
    y = y_true + err
    return np.where(quantised, np.round(y / res_safe) * res_safe, y)


@njit(cache=True)
def _analogue(y_true: np.ndarray, n: np.ndarray, bias: np.ndarray, drift: np.ndarray,
              phi: np.ndarray, q: np.ndarray, white: np.ndarray, quantised: np.ndarray,
              res_safe: np.ndarray, advance: bool) -> np.ndarray:
    """``_analogue_reference`` element by element, the same operations in the same order
    (bit-identical, tested): one call instead of a dozen small numpy operations."""
    m = y_true.size
    if advance:
        for i in range(m):
            drift[i] = phi[i] * drift[i] + q[i] * n[i]
    err = np.empty(m)
    for i in range(m):
        err[i] = bias[i] + drift[i] + white[i] * n[m + i]
    err[_I_AX] += GRAVITY_MPS2 * err[_I_PITCH]
    err[_I_AY] -= GRAVITY_MPS2 * err[_I_ROLL]
    e_h = err[_I_HEADING]
    vx, vy = y_true[_I_VX], y_true[_I_VY]
    err[_I_VX] += e_h * vy
    err[_I_VY] -= e_h * vx
    y = np.empty(m)
    for i in range(m):
        v = y_true[i] + err[i]
        y[i] = np.rint(v / res_safe[i]) * res_safe[i] if quantised[i] else v
    return y


@njit(cache=True)
def _measure_step(truth: np.ndarray, out: np.ndarray, perm: np.ndarray, wheel_speed_at: int,
                  n: np.ndarray, bias: np.ndarray, drift: np.ndarray, phi: np.ndarray,
                  q: np.ndarray, white: np.ndarray, quantised: np.ndarray,
                  res_safe: np.ndarray, angle: np.ndarray, omega_last: np.ndarray,
                  omega_out: np.ndarray, edge_index: np.ndarray, edge_time: np.ndarray,
                  ref_index: np.ndarray, ref_time: np.ndarray, tooth_error: np.ndarray,
                  pitch: float, count_method: bool, window_s: float, resolution_s: float,
                  t_s: float, dt: float) -> None:
    """``SensorModel.measure_vector_reference`` for a sample after the first (dt > 0) in
    one call: the analogue channels (``_analogue``) and the wheel-speed sensors
    (``_encoder_step``) with the same operations in the same order (tested equal)."""
    y = _analogue(truth[perm], n, bias, drift, phi, q, white, quantised, res_safe, True)
    for i in range(perm.size):
        out[perm[i]] = y[i]
    omega = truth[wheel_speed_at : wheel_speed_at + 4].copy()
    _encoder_step(angle, omega_last, omega, omega_out, edge_index, edge_time, ref_index,
                  ref_time, tooth_error, pitch, count_method, window_s, resolution_s, t_s, dt)
    omega_last[:] = omega
    out[wheel_speed_at : wheel_speed_at + 4] = omega_out


@njit(cache=True)
def _stamp(t: float, resolution_s: float) -> float:
    return math.floor(t / resolution_s + 1e-9) * resolution_s if resolution_s > 0.0 else t


@njit(cache=True)
def _encoder_step(angle: np.ndarray, omega_last: np.ndarray, omega: np.ndarray,
                  out: np.ndarray, edge_index: np.ndarray, edge_time: np.ndarray,
                  ref_index: np.ndarray, ref_time: np.ndarray, tooth_error: np.ndarray,
                  pitch: float, count_method: bool, window_s: float, resolution_s: float,
                  t_s: float, dt: float) -> None:
    """One window (dt > 0) of the four wheel-speed sensors and their evaluation, state
    updated in place: ``SensorModel._wheel_speeds_reference`` after its first sample, the
    same operations in the same order (tested bit-identical)."""
    z = tooth_error.shape[1]
    t0 = t_s - dt
    for w in range(4):
        a0 = angle[w]
        a1 = a0 + 0.5 * (omega_last[w] + omega[w]) * dt
        angle[w] = a1
        j = j0 = edge_index[w]
        crossed = j
        if a1 > a0:  # forward: edges j+1, j+2, ... up to a1
            while (j + 1) * pitch + tooth_error[w, (j + 1) % z] <= a1:
                j += 1
            crossed = j
        elif a1 < a0:  # backward: edges j, j-1, ...
            while j * pitch + tooth_error[w, j % z] > a1:
                j -= 1
            crossed = j + 1
        count = j - j0
        if count:
            ang = crossed * pitch + tooth_error[w, crossed % z]
            edge_time[w] = _stamp(t0 + dt * (ang - a0) / (a1 - a0), resolution_s)
            edge_index[w] = j
        if count_method:
            out[w] = count * pitch / window_s
            continue
        t_ref = ref_time[w]
        if count:
            t_new = edge_time[w]
            if t_ref == t_ref and t_new > t_ref:
                out[w] = (j - ref_index[w]) * pitch / (t_new - t_ref)
            ref_index[w] = j
            ref_time[w] = t_new
        elif t_ref == t_ref:
            cap = pitch / max(t_s - t_ref, 1e-9)
            if abs(out[w]) > cap:
                out[w] = math.copysign(cap, out[w])
        elif out[w] != 0.0:
            out[w] = 0.0
