"""The free-length maneuvers: the step yaw-rate input and the constant-radius circle.

No cones and no course end: their duration is a parameter (``sil run --duration``), and
their metrics are taken in a steady window. The circle's path integrates a piecewise-linear
curvature (straight, clothoid, arc) rather than a graph y = f(x).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ecu.reference import PathReference, YawRateReference
from sil.scenario.maneuver_model import BODY_WIDTH_M, DEFAULT_SPEED_MPS, Maneuver
from sil.scenario.paths import FINE_DX_M, PATH_DS_M
from sil.scenario.speeds import CIRCLE_SPEED_KMH


def _free_maneuver(name: str, reference: PathReference | YawRateReference, duration_s: float,
                   speed_mps: float, **fields: Any) -> Maneuver:
    """A maneuver without cones or gates: the free-length ones."""
    return Maneuver(name=name, reference=reference, duration_s=duration_s, speed_mps=speed_mps,
                    cones=np.zeros((0, 2)), lanes=[], **fields)


def build_step_yaw(
    speed_mps: float = DEFAULT_SPEED_MPS,
    target_yaw_rate_deg_s: float = 22.0,
    step_time_s: float = 1.0,
    ramp_s: float = 0.01,
    duration_s: float = 5.0,
    vehicle_width_m: float = BODY_WIDTH_M,
) -> Maneuver:
    """Step yaw-rate input: zero, then a ramp of ``ramp_s`` reaching the target at ``step_time_s``.

    The default ramp is one 10 ms control period, so the ECU sees 0 up to
    0.99 s and the full target from 1.00 s: a step "reaching 22 deg/s at 1 s".
    """
    if not 0.0 < ramp_s < step_time_s < duration_s:
        raise ValueError("need 0 < ramp_s < step_time_s < duration_s")
    target = math.radians(target_yaw_rate_deg_s)
    t = np.array([0.0, step_time_s - ramp_s, step_time_s, duration_s + 1.0])
    ref = YawRateReference(
        t_s=t,
        yaw_rate_rad_s=np.array([0.0, 0.0, target, target]),
        speed_mps=np.full(4, speed_mps),
    )
    return _free_maneuver(
        "step-yaw", ref, duration_s, speed_mps,
        description=(
            f"step yaw-rate input at {speed_mps * 3.6:.0f} km/h: 0 until "
            f"{step_time_s - ramp_s:.2f} s, linear ramp to {target_yaw_rate_deg_s:g} deg/s "
            f"reached at {step_time_s:.2f} s, held to {duration_s:g} s"
        ),
        vehicle_width_m=vehicle_width_m,
        step_time_s=step_time_s,
        target_yaw_rate_rad_s=target,
        steady_window_s=(step_time_s + 2.0, duration_s),
        params={"ramp_s": ramp_s},
    )


def build_circle(
    speed_mps: float = CIRCLE_SPEED_KMH / 3.6,
    radius_m: float = 50.0,
    lead_in_m: float = 20.0,
    entry_m: float = 20.0,
    duration_s: float = 20.0,
    vehicle_width_m: float = BODY_WIDTH_M,
) -> Maneuver:
    """Constant-radius turn: straight lead-in, clothoid entry, then a circle (left if radius > 0).

    Curvature is piecewise linear in s, so heading is integrated exactly by
    the trapezoid rule; x, y by the trapezoid rule on a 1 cm grid.
    """
    if radius_m == 0.0 or entry_m < 0.0:
        raise ValueError("need a non-zero radius and a non-negative entry length")
    kappa = 1.0 / radius_m
    total = lead_in_m + entry_m + speed_mps * duration_s + 40.0
    s_f = np.arange(-10.0, total + FINE_DX_M, FINE_DX_M)
    ramp = np.clip((s_f - lead_in_m) / entry_m, 0.0, 1.0) if entry_m > 0 else s_f >= lead_in_m
    k_f = kappa * np.asarray(ramp, dtype=float)
    ds = np.diff(s_f)
    heading = np.concatenate(([0.0], np.cumsum(0.5 * (k_f[1:] + k_f[:-1]) * ds)))
    xf = s_f[0] + np.concatenate(
        ([0.0], np.cumsum(0.5 * (np.cos(heading[1:]) + np.cos(heading[:-1])) * ds))
    )
    yf = np.concatenate(([0.0], np.cumsum(0.5 * (np.sin(heading[1:]) + np.sin(heading[:-1])) * ds)))
    step = round(PATH_DS_M / FINE_DX_M)
    idx = np.arange(0, s_f.size, step)
    ref = PathReference(
        s_m=s_f[idx] - s_f[0],
        x_m=xf[idx],
        y_m=yf[idx],
        heading_rad=heading[idx],
        curvature_1pm=k_f[idx],
        speed_mps=np.full(idx.size, speed_mps),
    )
    t_settle = (lead_in_m + entry_m) / speed_mps + 3.0
    return _free_maneuver(
        "circle", ref, duration_s, speed_mps,
        description=(
            f"constant radius {radius_m:g} m at {speed_mps * 3.6:.0f} km/h after a {lead_in_m:g} m "
            f"straight and a {entry_m:g} m clothoid; steady lateral acceleration "
            f"{speed_mps**2 / abs(radius_m):.2f} m/s^2"
        ),
        vehicle_width_m=vehicle_width_m,
        steady_window_s=(min(t_settle, duration_s), duration_s),
        params={"radius_m": radius_m, "entry_m": entry_m},
    )
