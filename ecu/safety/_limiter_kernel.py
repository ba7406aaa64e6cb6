"""Compiled (numba) form of ``Limiter.apply_reference``: one call for the eight demands.

The same rules in the same integer arithmetic: round each finite demand to its raw LSB
(half-even, as the codec's ``round``), pre-clamped so rounding cannot overflow; a non-finite
torque targets 0, a non-finite steering angle holds; then the rate window around the last
output and the magnitude limit, and the raw values back to SI as ``dbc.limits`` decodes
them. Every limit comes in as an argument (a cached kernel must not freeze a constant).
The test suite checks it against ``apply_reference`` at the exact boundaries and on random
and property-generated inputs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# raw limits, ``ints`` argument
TORQUE_MAX, TORQUE_RATE, STEER_MAX, STEER_RATE = 0, 1, 2, 3
# scaling and pre-clamps, ``floats`` argument
TORQUE_LSB, STEER_LSB_DEG, RAD2DEG, DEG2RAD, TORQUE_CLIP, STEER_CLIP = 0, 1, 2, 3, 4, 5


@njit(cache=True)
def _clamp(x: np.int64, lo: np.int64, hi: np.int64) -> np.int64:
    return lo if x < lo else hi if x > hi else x


@njit(cache=True)
def limit_step(torque_nm: np.ndarray, steer_rad: np.ndarray, raw: np.ndarray,
               ints: np.ndarray, floats: np.ndarray, out_torque_nm: np.ndarray,
               out_steer_rad: np.ndarray) -> int:
    """One period: ``raw`` (int64 (8,): torque FL..RR, then steering FL..RR) moves to the
    limited raw commands, ``out_*`` get their SI values. Returns the number of non-finite
    demand elements."""
    t_max, t_rate = ints[TORQUE_MAX], ints[TORQUE_RATE]
    s_max, s_rate = ints[STEER_MAX], ints[STEER_RATE]
    t_clip, s_clip = floats[TORQUE_CLIP], floats[STEER_CLIP]
    non_finite = 0
    for i in range(4):
        v = torque_nm[i]
        if math.isfinite(v):
            v = -t_clip if v < -t_clip else t_clip if v > t_clip else v
            t = _clamp(np.int64(np.rint(v / floats[TORQUE_LSB])), -2 * t_max, 2 * t_max)
        else:
            non_finite += 1
            t = np.int64(0)  # ramp toward 0 at the rate limit
        p = raw[i]
        raw[i] = _clamp(_clamp(t, p - t_rate, p + t_rate), -t_max, t_max)
        out_torque_nm[i] = raw[i] * floats[TORQUE_LSB]
        v = steer_rad[i]
        p = raw[4 + i]
        if math.isfinite(v):
            v = -s_clip if v < -s_clip else s_clip if v > s_clip else v
            s = _clamp(np.int64(np.rint(v * floats[RAD2DEG] / floats[STEER_LSB_DEG])),
                       -2 * s_max, 2 * s_max)
        else:
            non_finite += 1
            s = p  # hold
        raw[4 + i] = _clamp(_clamp(s, p - s_rate, p + s_rate), -s_max, s_max)
        out_steer_rad[i] = raw[4 + i] * floats[STEER_LSB_DEG] * floats[DEG2RAD]
    return non_finite
