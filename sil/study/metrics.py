"""Study-only metrics of one run (beyond ``sil.scenario.metrics.summarize``) and fast trace storage.

Computed by the study worker right after a run and cached with it, so they are part of
the run's outcome (this module is inside the study's code-version hash). Each function
states its definition; the report quotes them.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ecu.calibration import Calibration
from sil.rig.config import RunConfig
from sil.scenario import cache as maneuver_cache
from sil.scenario import maneuvers
from sil.scenario.metrics import command_chatter, step_response
from sil.scenario.trace import WHEEL_NAMES, Trace
from sil.study.attainable import run_attainable

#: A commanded lateral force counts for the sign-mismatch share only above this [N].
SIGN_MISMATCH_MIN_N = 500.0
#: Peak sideslip above this [deg] is reported as loss of stability (spin-out).
UNSTABLE_SIDESLIP_DEG = 10.0


def save_npz(trace: Trace, path: Path) -> None:
    """Store a trace as a compressed .npz of its columns (much faster to read than CSV)."""
    columns: dict[str, Any] = {name: trace[name] for name in trace.columns}
    np.savez_compressed(path, **columns)


def load_trace(run_dir: Path) -> Trace:
    """The trace of a run folder: trace.npz when present, else trace.csv."""
    npz = run_dir / "trace.npz"
    if npz.exists():
        with np.load(npz) as data:
            return Trace.from_columns({k: data[k] for k in data.files})
    return Trace.from_csv(run_dir / "trace.csv")


def _finite(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def utilisation(trace: Trace, mu: float) -> np.ndarray:
    """Real friction utilisation |f_true| / (mu fz_true) per row and wheel, (N, 4)."""
    fx, fy, fz = trace.wheels("fx_true_n"), trace.wheels("fy_true_n"), trace.wheels("fz_true_n")
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.hypot(fx, fy) / (mu * np.where(fz > 1.0, fz, np.nan))


def lateral_accel_response(trace: Trace, man: maneuvers.Maneuver) -> dict[str, float | None]:
    """Step-yaw: response of the real total lateral force, measured as m a_y (so as a_y).

    Target: mean a_y over the steady window. ``ay_rise_time_s`` is its 10-90 % rise from
    the step, ``ay_overshoot_pct`` its overshoot (the paper's "tire force overshooting",
    Figs. 12-13). Also ``fy_true_total_rise_time_s``: the same for the sum of the four
    wheel-frame lateral forces.
    """
    out: dict[str, float | None] = {}
    if man.steady_window_s is None or man.step_time_s is None:
        return out
    t = trace["t_s"]
    w = (t >= man.steady_window_s[0]) & (t <= man.steady_window_s[1])
    t_step = float(man.step_time_s) - float(man.params.get("ramp_s", 0.0))
    for name, sig in (("ay", trace["ay_mps2"]),
                      ("fy_true_total", np.sum(trace.wheels("fy_true_n"), axis=1))):
        target = float(np.nanmean(sig[w])) if np.any(w) else math.nan
        if not math.isfinite(target) or abs(target) < 1e-6:
            out[f"{name}_rise_time_s"] = None
            out[f"{name}_overshoot_pct"] = None
            continue
        sr = step_response(t, sig, target, t_step)
        out[f"{name}_rise_time_s"] = _finite(sr.rise_time_s)
        out[f"{name}_overshoot_pct"] = _finite(sr.overshoot_pct)
    return out


def extra_metrics(cfg: RunConfig, man: maneuvers.Maneuver, trace: Trace) -> dict:
    """The study's extra metrics of one run.

    - ``peak_utilisation_front`` / ``_rear``: max over the run and the axle's two wheels
      of |f_true| / (mu fz_true) (1 = saturated).
    - ``saturated_share_front`` / ``_rear``: share of rows with that utilisation >= 0.98.
    - ``cmd_real_gap_n``: mean over rows and wheels of |f_cmd - f_true| (vector, N):
      the discrepancy between allocated and real forces (Figs. 18, 19).
    - ``fy_exec_error_run_n``: mean over rows and wheels of |fy_cmd - fy_true| (N).
    - ``fy_sign_mismatch_share``: share of (row, wheel) with |fy_cmd| > 500 N whose real
      force has the opposite sign (Fig. 21's front-left tire).
    - ``unstable``: peak |sideslip| above 10 deg (spin-out).
    - ``command_chatter_worst`` / ``_signal``: the worst command chatter of the run
      (``sil.scenario.metrics.command_chatter``; the per-signal shares are in the
      summary's ``command_chatter``).
    - step-yaw: the lateral-force response of :func:`lateral_accel_response`.
    - ``attainable``: the plant's true one-period attainable force set against the
      constraint regions of each period (``sil.study.attainable.run_attainable``); its
      ``afv_overestimate`` / ``afv_coverage`` (p50, worst) also at the top level (AFV runs).
    """
    out: dict = {}
    if len(trace) == 0:
        return out
    util = utilisation(trace, cfg.mu)
    for axle, cols in (("front", [0, 1]), ("rear", [2, 3])):
        u = util[:, cols]
        out[f"peak_utilisation_{axle}"] = _finite(float(np.nanmax(u)) if np.any(np.isfinite(u))
                                                  else math.nan)
        out[f"saturated_share_{axle}"] = _finite(float(np.mean(np.nanmax(u, axis=1) >= 0.98)))
    if trace.has_data("fy_cmd_n_FL"):
        dfx = trace.wheels("fx_cmd_n") - trace.wheels("fx_true_n")
        dfy = trace.wheels("fy_cmd_n") - trace.wheels("fy_true_n")
        out["cmd_real_gap_n"] = _finite(float(np.nanmean(np.hypot(dfx, dfy))))
        out["fy_exec_error_run_n"] = _finite(float(np.nanmean(np.abs(dfy))))
        cmd, real = trace.wheels("fy_cmd_n"), trace.wheels("fy_true_n")
        big = np.abs(cmd) > SIGN_MISMATCH_MIN_N
        mism = big & (np.sign(cmd) != np.sign(real))
        out["fy_sign_mismatch_share"] = _finite(float(mism.sum() / big.sum()) if big.any()
                                                else 0.0)
    beta = np.degrees(np.abs(trace["sideslip_rad"])) if trace.has_data("sideslip_rad") else None
    if beta is not None:
        out["unstable"] = bool(np.nanmax(beta) > UNSTABLE_SIDESLIP_DEG)
    chatter = command_chatter(trace)
    out["command_chatter_worst"] = chatter["worst"]
    out["command_chatter_worst_signal"] = chatter["worst_signal"]
    if man.name == "step-yaw":
        out.update(lateral_accel_response(trace, man))
    ecu_mu = Calibration.load(cfg._calibration()).mu_nominal  # the ECU's regions use it
    att = run_attainable(trace, cfg.vehicle, cfg.actuators, cfg.mu, cfg.constraint,
                         region_mu=ecu_mu)
    if att is not None:
        out["attainable"] = att
        for key in ("afv_overestimate", "afv_coverage"):
            if key in att:
                out[key] = att[key]
    out["wheels"] = list(WHEEL_NAMES)
    return out


def extra_from_run_dir(cfg: RunConfig, run_dir: Path) -> dict:
    """Read a finished run's trace.csv, store trace.npz beside it, return its extra metrics."""
    trace = Trace.from_csv(run_dir / "trace.csv")
    save_npz(trace, run_dir / "trace.npz")
    man = maneuver_cache.build(cfg.maneuver, speed_mps=cfg.speed_mps)
    return extra_metrics(cfg, man, trace)
