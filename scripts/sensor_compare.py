"""Ideal against realistic sensors, closed loop in lockstep: tracking, load estimation, chatter.

For each maneuver and sensor mode (and seed) one lockstep run of the full method; prints
the max lateral error, the max yaw-rate error (both against plant truth), the RMS error of
the estimated wheel loads against the true ones, and the command chatter share (periods
whose first difference reverses sign with both steps above 5 Nm / 0.05 deg).

Usage: .venv/bin/python scripts/sensor_compare.py [--maneuvers dlc slalom ...] [--seeds 0 1]
       [--load ltrpz] [--loads st ltxy ltrpz]
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

import numpy as np

from sil.rig.config import RunConfig
from sil.rig.run import run
from sil.scenario.trace import Trace, wheel_columns


def chatter_share(u: np.ndarray, threshold: float) -> float:
    d = np.diff(u)
    a, b = d[1:], d[:-1]
    rev = (a * b < 0.0) & (np.abs(a) > threshold) & (np.abs(b) > threshold)
    return float(rev.mean()) if rev.size else 0.0


def _f(v: float | None, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def run_one(cfg: RunConfig, root: Path) -> dict:
    out = root / f"{cfg.maneuver}-{cfg.sensors}-{cfg.seed}-{cfg.load}"
    s = run(cfg, out, progress=False, plots=False)
    tr = Trace.from_csv(out / "trace.csv")
    fz = np.column_stack([tr[c] for c in wheel_columns("fz_true_n")])
    fz_hat = np.column_stack([tr[c] for c in wheel_columns("fz_hat_n")])
    tq = [chatter_share(tr[c], 5.0) for c in wheel_columns("torque_cmd_nm")]
    st = [chatter_share(tr[c], math.radians(0.05)) for c in wheel_columns("steer_cmd_rad")]
    return {
        "max_lat_m": s.get("max_lateral_error_m"),
        "max_yaw_err_deg_s": s.get("max_yaw_rate_error_deg_s"),
        "load_rms_n": float(np.sqrt(np.nanmean((fz_hat - fz) ** 2))),
        "load_err_pct": s.get("load_estimation_error_pct"),
        "chatter_torque_worst": max(tq),
        "chatter_steer_worst": max(st),
        "overruns": s["overruns"],
        "limit_violations": s["limit_violations"],
        "safe": s["safe_state_entered"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maneuvers", nargs="+", default=["step-yaw", "dlc", "dlc-limit",
                                                       "slalom", "circle"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--loads", nargs="+", default=["ltrpz"])
    ap.add_argument("--json", type=Path, help="also write the results here")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for man in args.maneuvers:
            for load in args.loads:
                for sensors, seeds in (("ideal", [0]), ("realistic", args.seeds)):
                    for seed in seeds:
                        cfg = RunConfig(maneuver=man, mode="lockstep", sensors=sensors,
                                        seed=seed, load=load)
                        r = run_one(cfg, Path(tmp))
                        r.update(maneuver=man, sensors=sensors, seed=seed, load=load)
                        rows.append(r)
                        print(f"{man:9s} {load:5s} {sensors:9s} seed {seed}: "
                              f"max lat {_f(r['max_lat_m'])} m  "
                              f"yaw-rate err {_f(r['max_yaw_err_deg_s'], 2)} deg/s  "
                              f"load rms {r['load_rms_n']:.0f} N ({_f(r['load_err_pct'], 1)} %)  "
                              f"chatter torque "
                              f"{100 * r['chatter_torque_worst']:.1f} % steer "
                              f"{100 * r['chatter_steer_worst']:.1f} %  overruns "
                              f"{r['overruns']} viol {r['limit_violations']} safe {r['safe']}",
                              flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
