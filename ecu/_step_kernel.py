"""Compiled per-period helpers of ``Controller.step`` (numba, cached on disk).

Each kernel does what a readable numpy/Python form in :mod:`ecu.controller` does (kept
there as the reference, the test suite checks them equal), on the (4,) float64 arrays of
one period, without temporaries or per-element interpreter work.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _plausible_into(src: np.ndarray, dst: np.ndarray, lo: float, hi: float) -> bool:
    """dst[i] = src[i] where lo <= src[i] <= hi (False for NaN); True if every one was."""
    ok = True
    for i in range(4):
        v = src[i]
        if lo <= v <= hi:
            dst[i] = v
        else:
            ok = False
    return ok


@njit(cache=True)
def sanitise_arrays(
    a0: np.ndarray, a1: np.ndarray, a2: np.ndarray, a3: np.ndarray, a4: np.ndarray,
    d0: np.ndarray, d1: np.ndarray, d2: np.ndarray, d3: np.ndarray, d4: np.ndarray,
    bounds: np.ndarray,
) -> int:
    """The sanitiser's five wheel arrays: plausible elements copied into the held ones.

    bounds (5, 2): [lo, hi] per array. Returns a bit mask, bit k set when array k had an
    implausible (or non-finite) element."""
    mask = 0
    if not _plausible_into(a0, d0, bounds[0, 0], bounds[0, 1]):
        mask |= 1
    if not _plausible_into(a1, d1, bounds[1, 0], bounds[1, 1]):
        mask |= 2
    if not _plausible_into(a2, d2, bounds[2, 0], bounds[2, 1]):
        mask |= 4
    if not _plausible_into(a3, d3, bounds[3, 0], bounds[3, 1]):
        mask |= 8
    if not _plausible_into(a4, d4, bounds[4, 0], bounds[4, 1]):
        mask |= 16
    return mask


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


@njit(cache=True)
def lowpass_step(y: np.ndarray, x: np.ndarray, beta: float) -> np.ndarray:
    """A new (4,) array y + beta (x - y): one step of the exact first-order low-pass."""
    out = np.empty(4)
    for i in range(4):
        out[i] = y[i] + beta * (x[i] - y[i])
    return out
