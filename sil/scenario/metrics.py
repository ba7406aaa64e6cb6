"""Metrics of a run: pure functions over a reference, a maneuver and a trace.

Every function states the definition it computes; ``docs/maneuvers.md``
collects them. Conventions: lateral error is the signed distance from the CG
to the reference polyline, positive when the car is left of the path (ISO 8855
y left); "mean" lateral error is the mean of its absolute value over the run.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from dbc import limits
from ecu.reference import PathReference, YawRateReference
from sil.scenario.geometry import (  # noqa: F401  (re-exported: the metrics' public API)
    body_corners,
    cones_struck,
    lane_excursion,
    lateral_error,
    max_abs,
    mean_abs,
    project_to_path,
)
from sil.scenario.trace import WHEEL_NAMES, Trace

if TYPE_CHECKING:
    from sil.scenario.maneuvers import Maneuver


# ---------------------------------------------------------------------------
# time responses


@dataclass(frozen=True)
class StepResponse:
    """Step-response figures of a signal towards a target (NaN where undefined)."""

    rise_time_s: float
    settling_time_s: float
    overshoot_pct: float
    peak: float
    peak_time_s: float


def _crossing_time(t: np.ndarray, u: np.ndarray, level: float) -> float:
    """First time the normalised signal u reaches ``level`` (linear interpolation)."""
    idx = np.flatnonzero(u >= level)
    if idx.size == 0:
        return math.nan
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    u0, u1 = u[i - 1], u[i]
    return float(t[i - 1] + (level - u0) / (u1 - u0) * (t[i] - t[i - 1]))


def step_response(
    t_s: np.ndarray, y: np.ndarray, target: float, t_step_s: float, band: float = 0.05
) -> StepResponse:
    """Rise time, settling time, overshoot and peak of a response to a step at ``t_step_s``.

    Only samples at t >= t_step_s count; the signal is normalised u = y/target.
    rise time: time from first reaching u = 0.1 to first reaching u = 0.9
    (10-90 %), crossing times linearly interpolated. settling time: from the
    step to the moment after which |u - 1| <= ``band`` for good (the last exit
    from the band, interpolated; 0 if never outside; NaN if it ends outside).
    overshoot: 100 (max u - 1) in percent, floored at 0. For a first-order lag
    u = 1 - exp(-(t - t_step)/tau): rise 2.197 tau, settling 2.996 tau (5 %).
    """
    if target == 0.0:
        raise ValueError("step target must be non-zero")
    t = np.asarray(t_s, dtype=float)
    yy = np.asarray(y, dtype=float)
    keep = (t >= t_step_s) & np.isfinite(yy)
    t, yy = t[keep], yy[keep]
    if t.size < 2:
        nan = math.nan
        return StepResponse(nan, nan, nan, nan, nan)
    u = yy / target
    rise = _crossing_time(t, u, 0.9) - _crossing_time(t, u, 0.1)
    dev = np.abs(u - 1.0) - band
    outside = np.flatnonzero(dev > 0.0)
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == u.size - 1:
        settle = math.nan
    else:
        i = int(outside[-1])
        d0, d1 = dev[i], dev[i + 1]
        t_exit = t[i] + d0 / (d0 - d1) * (t[i + 1] - t[i])
        settle = float(t_exit - t_step_s)
    ipk = int(np.argmax(u))
    return StepResponse(
        rise_time_s=float(rise),
        settling_time_s=settle,
        overshoot_pct=float(max(0.0, 100.0 * (u[ipk] - 1.0))),
        peak=float(yy[ipk]),
        peak_time_s=float(t[ipk]),
    )


def yaw_rate_peaks(
    t_s: np.ndarray, yaw_rate_rad_s: np.ndarray, threshold_rad_s: float
) -> list[tuple[float, float]]:
    """The extremum of each lobe of a weaving signal, as (time, value) pairs.

    A lobe is a maximal stretch over which the signal keeps one sign, counting
    only samples with |r| >= ``threshold_rad_s`` (smaller samples neither start
    a lobe nor end one, which makes noise around zero harmless). Consecutive
    peaks therefore alternate in sign.
    """
    t = np.asarray(t_s, dtype=float)
    r = np.asarray(yaw_rate_rad_s, dtype=float)
    peaks: list[tuple[float, float]] = []
    sign = 0
    best_i = -1
    for i in np.flatnonzero(np.isfinite(r) & (np.abs(r) >= threshold_rad_s)):
        si = 1 if r[i] > 0 else -1
        if si != sign:
            if best_i >= 0:
                peaks.append((float(t[best_i]), float(r[best_i])))
            sign, best_i = si, int(i)
        elif abs(r[i]) > abs(r[best_i]):
            best_i = int(i)
    if best_i >= 0:
        peaks.append((float(t[best_i]), float(r[best_i])))
    return peaks


# ---------------------------------------------------------------------------
# force and load errors


def _window_mask(t: np.ndarray, window_s: tuple[float, float] | None) -> np.ndarray:
    if window_s is None:
        return np.ones(t.shape, dtype=bool)
    return (t >= window_s[0]) & (t <= window_s[1])


def force_execution_error(
    trace: Trace, window_s: tuple[float, float] | None = None, axis: str = "fy"
) -> dict[str, float]:
    """Execution error of the allocated tire forces over a window.

    Per tire i: mean over the window of |f_cmd_i - f_true_i| (``axis`` "fy" or
    "fx", wheel frame, columns fy_cmd_n_w / fy_true_n_w). ``mean_per_tire``:
    the average of the four. ``total_signed``: mean of sum_i (f_cmd_i -
    f_true_i), positive when the tires deliver less than commanded (for
    positive commands); ``total_abs``: mean of |sum_i (f_cmd_i - f_true_i)|.
    These are the paper's "192 N per tire, 752 N total" (Fig. 24).
    """
    t = trace["t_s"]
    mask = _window_mask(t, window_s)
    cmd = trace.wheels(f"{axis}_cmd_n")[mask]
    true = trace.wheels(f"{axis}_true_n")[mask]
    diff = cmd - true
    ok = np.all(np.isfinite(diff), axis=1)
    diff = diff[ok]
    out: dict[str, float] = {}
    if diff.shape[0] == 0:
        for w in WHEEL_NAMES:
            out[w] = math.nan
        out.update(mean_per_tire=math.nan, total_signed=math.nan, total_abs=math.nan)
        return out
    per = np.mean(np.abs(diff), axis=0)
    for w, v in zip(WHEEL_NAMES, per, strict=True):
        out[w] = float(v)
    total = np.sum(diff, axis=1)
    out["mean_per_tire"] = float(np.mean(per))
    out["total_signed"] = float(np.mean(total))
    out["total_abs"] = float(np.mean(np.abs(total)))
    return out


def static_loads(trace: Trace, until_s: float = 0.5) -> np.ndarray:
    """Per-wheel static load [N]: the mean true load over the first ``until_s`` of the run.

    Every maneuver drives straight at constant speed at first, so this is the
    static load plus the small drag/rolling-resistance pitch transfer.
    """
    t = trace["t_s"]
    mask = t <= t[0] + until_s
    return np.nanmean(trace.wheels("fz_true_n")[mask], axis=0)


def load_estimation_error(
    fz_hat_n: np.ndarray, fz_true_n: np.ndarray, fz_static_n: np.ndarray,
    normaliser: str = "transfer",
) -> float:
    """Vertical-load estimation error in percent (our Table IV definition).

    The paper does not define its Table IV error, so we state ours:
    ``"transfer"`` (the one reported as Table IV)::

        100 * sum_t sum_i |fz_hat_i - fz_true_i| / sum_t sum_i |fz_true_i - fz_static_i|

    i.e. the share of the actual load transfer the estimator gets wrong.
    The static estimate (ST) scores about 100 % by construction whatever the
    maneuver; a perfect estimator 0 %. Sums over time (not a mean of
    per-sample ratios) keep straight driving, where the transfer is near zero,
    from dominating. ``"load"``: the same numerator over sum_t sum_i fz_true_i
    (error relative to the load itself; much smaller numbers).
    Arrays are (N, 4); rows with any NaN are dropped.
    """
    hat = np.asarray(fz_hat_n, dtype=float)
    true = np.asarray(fz_true_n, dtype=float)
    ok = np.all(np.isfinite(hat), axis=1) & np.all(np.isfinite(true), axis=1)
    hat, true = hat[ok], true[ok]
    num = float(np.sum(np.abs(hat - true)))
    if normaliser == "transfer":
        den = float(np.sum(np.abs(true - np.asarray(fz_static_n, dtype=float)[None, :])))
    elif normaliser == "load":
        den = float(np.sum(np.abs(true)))
    else:
        raise ValueError(f"normaliser must be 'transfer' or 'load', not {normaliser!r}")
    return 100.0 * num / den if den > 0.0 else math.nan


def percentiles(values: Iterable[float]) -> dict[str, float]:
    """{"p50", "p99", "max"} of the finite values (linear-interpolated percentiles; NaN if none)."""
    v = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"p50": math.nan, "p99": math.nan, "max": math.nan}
    return {
        "p50": float(np.percentile(v, 50)),
        "p99": float(np.percentile(v, 99)),
        "max": float(np.max(v)),
    }


# ---------------------------------------------------------------------------
# command quality

#: A command step counts towards chatter only above these magnitudes (strictly greater).
CHATTER_TORQUE_NM = 5.0
CHATTER_STEER_DEG = 0.05
#: The eight actuator command signals, named as in summary.json (wheel order FL FR RL RR).
CHATTER_SIGNALS: tuple[str, ...] = tuple(f"torque_{w}" for w in WHEEL_NAMES) + tuple(
    f"steer_{w}" for w in WHEEL_NAMES
)


def chatter_share(values: np.ndarray, threshold: float) -> float:
    """Share of periods in which a command reverses direction with two large steps.

    For a sampled command u (one value per control period, non-finite samples dropped),
    period k counts when (u_k - u_{k-1}) (u_{k-1} - u_{k-2}) < 0 and both |differences|
    are strictly greater than ``threshold``. The share is the count over the number of
    periods where the test can be made (samples - 2); NaN with fewer than 3 samples.
    A period-2 square wave of amplitude above the threshold scores 1, a smooth signal
    (steps below the threshold, or no sign change) 0. Integer inputs (raw CAN units)
    are compared exactly.
    """
    u = np.asarray(values)
    if u.dtype.kind == "f":
        u = u[np.isfinite(u)]
    if u.size < 3:
        return math.nan
    d = np.diff(u)
    big = np.abs(d) > threshold
    rev = (np.sign(d[1:]) * np.sign(d[:-1]) < 0) & big[1:] & big[:-1]
    return float(np.count_nonzero(rev)) / float(u.size - 2)


def chatter_summary(shares: dict[str, float]) -> dict[str, object]:
    """``{signal: share, ..., "worst": share, "worst_signal": name}`` (NaN shares as None)."""
    out: dict[str, object] = {k: _finite_or_none(v) for k, v in shares.items()}
    finite = {k: v for k, v in shares.items() if math.isfinite(v)}
    if finite:
        name = max(finite, key=lambda k: finite[k])
        out["worst"], out["worst_signal"] = finite[name], name
    else:
        out["worst"], out["worst_signal"] = None, None
    return out


def command_chatter(trace: Trace) -> dict[str, object]:
    """Chatter of the eight commands in a trace (``torque_cmd_nm_w``, ``steer_cmd_rad_w``).

    The commands are the limiter's outputs, which are whole CAN LSBs (0.1 Nm, 0.01 deg):
    they are compared in those raw units, as the bus check does from ``bus.blf``, so the
    two give the same figure (5 Nm = 50 LSB, 0.05 deg = 5 LSB, both strictly exceeded).
    """
    shares: dict[str, float] = {}
    for w in WHEEL_NAMES:
        for kind, col, lsb, thr in (
            ("torque", f"torque_cmd_nm_{w}", limits.TORQUE_LSB_NM, CHATTER_TORQUE_NM),
            ("steer", f"steer_cmd_rad_{w}", math.radians(limits.STEER_LSB_DEG),
             math.radians(CHATTER_STEER_DEG)),
        ):
            u = trace.get(col)
            if u is None:
                shares[f"{kind}_{w}"] = math.nan
                continue
            u = u[np.isfinite(u)]
            raw = np.rint(u / lsb).astype(np.int64)
            shares[f"{kind}_{w}"] = chatter_share(raw, round(thr / lsb))
    return chatter_summary({k: shares[k] for k in CHATTER_SIGNALS})


# ---------------------------------------------------------------------------
# summary


def reference_yaw_rate(reference: PathReference | YawRateReference, trace: Trace) -> np.ndarray:
    """Reference yaw rate at each trace row [rad/s].

    Paths: curvature x reference speed at the CG's projection onto the path.
    Yaw-rate profiles: the profile at the row's time (linear interpolation,
    held outside), the same rule the ECU uses.
    """
    if isinstance(reference, YawRateReference):
        return np.interp(trace["t_s"], reference.t_s, reference.yaw_rate_rad_s)
    s, _ = project_to_path(reference, trace["x_m"], trace["y_m"], along=True)
    return _path_yaw_rate(reference, s)


def _path_yaw_rate(reference: PathReference, s_m: np.ndarray) -> np.ndarray:
    """Curvature x reference speed at stations ``s_m`` [rad/s]."""
    kappa = np.interp(s_m, reference.s_m, reference.curvature_1pm)
    speed = np.interp(s_m, reference.s_m, reference.speed_mps)
    return kappa * speed


def sideslip(trace: Trace) -> np.ndarray:
    """CG sideslip [rad]: the ``sideslip_rad`` column, else atan2(vy, vx)."""
    if trace.has_data("sideslip_rad"):
        return trace["sideslip_rad"]
    return np.arctan2(trace["vy_mps"], trace["vx_mps"])


def _finite_or_none(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def summarize(maneuver: Maneuver, trace: Trace) -> dict[str, object]:
    """Tracking metrics of a run for ``summary.json`` / ``results.json``.

    Always: ``max_lateral_error_m``, ``mean_lateral_error_m`` (None for the
    step-yaw maneuver, which has no path), ``max_yaw_rate_error_deg_s`` (max
    over the run of |r - r_ref|, r_ref from reference_yaw_rate; for step-yaw
    this includes the step itself), ``peak_sideslip_deg``,
    ``load_estimation_error_pct`` (transfer definition) and
    ``load_estimation_error_of_load_pct`` when load columns are present.
    step-yaw adds the step response of the yaw rate (rise, settling,
    overshoot), ``steady_yaw_rate_error_deg_s`` (mean |r - r_ref| in the
    steady window) and the steady lateral-force execution error.
    dlc and dlc-limit (any maneuver with cones and gates) add ``cones_struck``
    and ``max_lane_excursion_m``; slalom adds
    ``cones_struck`` and the yaw-rate peaks; circle the steady yaw-rate error.
    Values that cannot be computed are None.
    """
    t = trace["t_s"]
    r = trace["yaw_rate_rad_s"]
    out: dict[str, object] = {"maneuver": maneuver.name, "rows": len(trace)}
    if isinstance(maneuver.reference, PathReference):
        # one projection serves both the reference yaw rate and the lateral error
        s, e = project_to_path(maneuver.reference, trace["x_m"], trace["y_m"], along=True)
        r_ref = _path_yaw_rate(maneuver.reference, s)
        out["max_lateral_error_m"] = _finite_or_none(max_abs(e))
        out["mean_lateral_error_m"] = _finite_or_none(mean_abs(e))
    else:
        r_ref = reference_yaw_rate(maneuver.reference, trace)
        out["max_lateral_error_m"] = None
        out["mean_lateral_error_m"] = None
    out["max_yaw_rate_error_deg_s"] = _finite_or_none(math.degrees(max_abs(r - r_ref)))
    beta = sideslip(trace)
    out["peak_sideslip_deg"] = _finite_or_none(math.degrees(max_abs(beta)))

    if trace.has_data("fz_hat_n_FL") and trace.has_data("fz_true_n_FL"):
        fz_static = static_loads(trace)
        hat, true = trace.wheels("fz_hat_n"), trace.wheels("fz_true_n")
        out["load_estimation_error_pct"] = _finite_or_none(
            load_estimation_error(hat, true, fz_static, "transfer")
        )
        out["load_estimation_error_of_load_pct"] = _finite_or_none(
            load_estimation_error(hat, true, fz_static, "load")
        )

    window = maneuver.steady_window_s
    if maneuver.name == "step-yaw" and maneuver.target_yaw_rate_rad_s is not None:
        t_step = float(maneuver.step_time_s or 0.0) - float(maneuver.params.get("ramp_s", 0.0))
        sr = step_response(t, r, maneuver.target_yaw_rate_rad_s, t_step)
        out["yaw_rise_time_s"] = _finite_or_none(sr.rise_time_s)
        out["yaw_settling_time_s"] = _finite_or_none(sr.settling_time_s)
        out["yaw_overshoot_pct"] = _finite_or_none(sr.overshoot_pct)
        out["yaw_peak_deg_s"] = _finite_or_none(math.degrees(sr.peak))
    if window is not None and maneuver.name in ("step-yaw", "circle"):
        mask = _window_mask(t, window)
        out["steady_yaw_rate_error_deg_s"] = _finite_or_none(
            math.degrees(mean_abs((r - r_ref)[mask]))
        )
        if trace.has_data("fy_cmd_n_FL") and trace.has_data("fy_true_n_FL"):
            fe = force_execution_error(trace, window, "fy")
            out["fy_exec_error_n"] = {k: _finite_or_none(v) for k, v in fe.items()}
        out["steady_window_s"] = list(window)
    if maneuver.cones.shape[0] and trace.has_data("yaw_rad"):
        struck = cones_struck(
            trace["x_m"], trace["y_m"], trace["yaw_rad"], maneuver.cones,
            maneuver.body_front_m, maneuver.body_rear_m, maneuver.vehicle_width_m,
        )
        out["cones_struck"] = int(struck.size)
    if maneuver.lanes and trace.has_data("yaw_rad"):
        exc = lane_excursion(
            trace["x_m"], trace["y_m"], trace["yaw_rad"], maneuver.lanes,
            maneuver.body_front_m, maneuver.body_rear_m, maneuver.vehicle_width_m,
        )
        finite = exc[np.isfinite(exc)]
        worst = float(np.max(finite)) if finite.size else math.nan
        out["max_lane_excursion_m"] = _finite_or_none(worst)
    if maneuver.name == "slalom":
        ref_peak = max_abs(r_ref)
        peaks = yaw_rate_peaks(t, r, 0.2 * ref_peak if math.isfinite(ref_peak) else 0.0)
        vals = np.array([abs(v) for _, v in peaks])
        out["yaw_rate_peaks_deg_s"] = [round(math.degrees(v), 4) for _, v in peaks]
        out["yaw_rate_peak_max_deg_s"] = _finite_or_none(
            math.degrees(float(np.max(vals))) if vals.size else math.nan
        )
        out["yaw_rate_peak_mean_deg_s"] = _finite_or_none(
            math.degrees(float(np.mean(vals))) if vals.size else math.nan
        )
        out["reference_yaw_rate_peak_deg_s"] = _finite_or_none(math.degrees(ref_peak))
    return out
